"""The viewer's fly camera: WASD + mouse look, speed control, bookmarks 1-9, teleport to a clicked point.

Pure state and arithmetic (no window): the app feeds it held keys, mouse deltas and scroll, and asks it for
a :class:`clipgi.Camera` of the window's size every frame. Yaw 0 looks along -Z, yaw 90 along +X (degrees);
pitch up is positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..scene.camera import Camera

MIN_SPEED, MAX_SPEED = 0.01, 500.0  # m/s
SCROLL_STEP = 1.25  # speed factor per scroll notch
SHIFT_FACTOR = 4.0  # shift held: this much faster
MOUSE_DEG_PER_PIXEL = 0.15
PITCH_LIMIT = 89.0
TELEPORT_STANDOFF = 2.0  # m: a teleport stops this far short of the clicked point, at eye height above it
EYE_HEIGHT = 1.7


@dataclass
class Bookmark:
    position: np.ndarray
    yaw: float
    pitch: float


@dataclass
class FlyCamera:
    position: np.ndarray
    yaw: float = 0.0
    pitch: float = 0.0
    speed: float = 5.0  # m/s
    fov_deg: float = 60.0
    bookmarks: dict = field(default_factory=dict)  # digit 1..9 -> Bookmark

    @classmethod
    def from_camera(cls, cam: Camera, speed: float | None = None) -> FlyCamera:
        f = cam.forward
        yaw = math.degrees(math.atan2(f[0], -f[2]))
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, float(f[1])))))
        dist = float(np.linalg.norm(cam.target - cam.position))
        return cls(
            np.array(cam.position, float), yaw, pitch, speed or max(2.0, min(20.0, dist / 4)), cam.fov_deg
        )

    # -- frame ----------------------------------------------------------------------------------------
    @property
    def forward(self) -> np.ndarray:
        y, p = math.radians(self.yaw), math.radians(self.pitch)
        return np.array([math.cos(p) * math.sin(y), math.sin(p), -math.cos(p) * math.cos(y)])

    @property
    def right(self) -> np.ndarray:
        y = math.radians(self.yaw)
        return np.array([math.cos(y), 0.0, math.sin(y)])

    def camera(self, width: int, height: int) -> Camera:
        return Camera(
            self.position, self.position + self.forward, fov_deg=self.fov_deg, width=width, height=height
        )

    # -- input ----------------------------------------------------------------------------------------
    def move(self, dt: float, forward: float = 0.0, right: float = 0.0, up: float = 0.0, fast: bool = False):
        """Fly for ``dt`` seconds; forward / right / up in [-1, 1] (W-S, D-A, E-Q)."""
        v = forward * self.forward + right * self.right + up * np.array([0.0, 1.0, 0.0])
        n = float(np.linalg.norm(v))
        if n > 0:
            self.position = (
                self.position + v / max(n, 1.0) * self.speed * (SHIFT_FACTOR if fast else 1.0) * dt
            )

    def look(self, dx_pixels: float, dy_pixels: float):
        """Mouse look: dx right turns right, dy down looks down."""
        self.yaw = (self.yaw + dx_pixels * MOUSE_DEG_PER_PIXEL) % 360.0
        self.pitch = max(-PITCH_LIMIT, min(PITCH_LIMIT, self.pitch - dy_pixels * MOUSE_DEG_PER_PIXEL))

    def scroll(self, notches: float):
        self.speed = max(MIN_SPEED, min(MAX_SPEED, self.speed * SCROLL_STEP**notches))

    # -- bookmarks and teleport -------------------------------------------------------------------------
    def save_bookmark(self, digit: int):
        self.bookmarks[int(digit)] = Bookmark(self.position.copy(), self.yaw, self.pitch)

    def recall_bookmark(self, digit: int) -> bool:
        b = self.bookmarks.get(int(digit))
        if b is None:
            return False
        self.position, self.yaw, self.pitch = b.position.copy(), b.yaw, b.pitch
        return True

    def teleport(self, point, normal=None):
        """Jump next to the world ``point`` (e.g. the g-buffer position under the cursor), keeping the view
        direction: TELEPORT_STANDOFF metres back along the view, at least EYE_HEIGHT above the point when it
        is on an upward surface (ground, a floor)."""
        p = np.asarray(point, float)
        f = self.forward
        target = p - f * TELEPORT_STANDOFF
        if normal is not None and float(np.asarray(normal)[1]) > 0.7:
            target = p + np.array([0.0, EYE_HEIGHT, 0.0]) - np.array([f[0], 0.0, f[2]]) * TELEPORT_STANDOFF
        self.position = target
