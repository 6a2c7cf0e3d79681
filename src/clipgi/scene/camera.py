"""A pinhole camera (OpenGL conventions: right-handed, looks along -Z in camera space)."""

from __future__ import annotations

import math

import numpy as np

from ..validation import check_int, check_number, check_vector

MAX_SIDE = 16384  # pixels: the largest image side (GL_MAX_TEXTURE_SIZE of common drivers); more is a typo


def _vec3(v, name):
    return check_vector(v, f"Camera {name}")


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~30 us a call in its axis handling; the renderer asks for the
    camera frame dozens of times a frame)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / math.sqrt(float(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))


class Camera:
    """Camera(position, target, up=(0,1,0), fov_deg=60, width=640, height=360).

    ``fov_deg`` is the vertical field of view. ``camera_from_world`` (the view matrix) and
    ``clip_from_camera`` (the projection) are 4x4 float64 in OpenGL conventions.
    """

    def __init__(self, position, target, up=(0.0, 1.0, 0.0), fov_deg: float = 60.0, width: int = 640,
                 height: int = 360, near: float = 0.05, far: float = 5000.0):
        self.position = _vec3(position, "position")
        self.target = _vec3(target, "target")
        self.up = _vec3(up, "up")
        if np.linalg.norm(self.target - self.position) < 1e-9:
            raise ValueError("Camera target must differ from position")
        if np.linalg.norm(self.up) < 1e-12:
            raise ValueError("Camera up must not be the zero vector")
        f = self.target - self.position
        if np.linalg.norm(np.cross(f / np.linalg.norm(f), self.up / np.linalg.norm(self.up))) < 1e-6:
            raise ValueError("Camera up must not be parallel to the view direction")
        self.fov_deg = check_number(fov_deg, "Camera fov_deg", lo=0.0, hi=180.0, lo_open=True, hi_open=True)
        self.width = check_int(width, "Camera width", lo=1, hi=MAX_SIDE)
        self.height = check_int(height, "Camera height", lo=1, hi=MAX_SIDE)
        self.near = check_number(near, "Camera near", lo=0.0, lo_open=True)
        self.far = check_number(far, "Camera far", lo=0.0, lo_open=True)
        if not self.near < self.far:
            raise ValueError(f"Camera needs 0 < near < far, got near {self.near:g}, far {self.far:g}")

    # -- frame ----------------------------------------------------------------------------------
    @property
    def forward(self) -> np.ndarray:
        return _unit(self.target - self.position)

    @property
    def right(self) -> np.ndarray:
        return _unit(_cross(self.forward, self.up))

    @property
    def true_up(self) -> np.ndarray:
        return _cross(self.right, self.forward)

    @property
    def aspect(self) -> float:
        return self.width / self.height

    @property
    def camera_from_world(self) -> np.ndarray:
        """The view matrix."""
        f = self.forward
        r = _unit(_cross(f, self.up))
        u = _cross(r, f)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = r, u, -f
        m[:3, 3] = -m[:3, :3] @ self.position
        return m

    @property
    def world_from_camera(self) -> np.ndarray:
        return np.linalg.inv(self.camera_from_world)

    @property
    def clip_from_camera(self) -> np.ndarray:
        """OpenGL perspective projection (depth to [-1, 1])."""
        t = 1.0 / math.tan(math.radians(self.fov_deg) / 2)
        n, fa = self.near, self.far
        m = np.zeros((4, 4))
        m[0, 0] = t / self.aspect
        m[1, 1] = t
        m[2, 2] = (fa + n) / (n - fa)
        m[2, 3] = 2 * fa * n / (n - fa)
        m[3, 2] = -1.0
        return m

    @property
    def clip_from_world(self) -> np.ndarray:
        return self.clip_from_camera @ self.camera_from_world

    view_matrix = camera_from_world
    projection_matrix = clip_from_camera

    def pixel_directions(self) -> np.ndarray:
        """Unit world-space directions through each pixel centre, (H, W, 3) float32; row 0 is the top."""
        t = math.tan(math.radians(self.fov_deg) / 2)
        xs = ((np.arange(self.width) + 0.5) / self.width * 2 - 1) * t * self.aspect
        ys = (1 - (np.arange(self.height) + 0.5) / self.height * 2) * t
        x, y = np.meshgrid(xs, ys)
        d = x[..., None] * self.right + y[..., None] * self.true_up + self.forward
        return (d / np.linalg.norm(d, axis=-1, keepdims=True)).astype(np.float32)

    def with_size(self, width: int, height: int) -> Camera:
        return Camera(self.position, self.target, self.up, self.fov_deg, width, height, self.near, self.far)

    def moved_to(self, position, target) -> Camera:
        return Camera(position, target, self.up, self.fov_deg, self.width, self.height, self.near, self.far)

    def __repr__(self) -> str:
        p, t = np.round(self.position, 3).tolist(), np.round(self.target, 3).tolist()
        return f"Camera(position={p}, target={t}, fov_deg={self.fov_deg:g}, size={self.width}x{self.height})"
