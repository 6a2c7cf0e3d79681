"""Debug views drawn over a rendered image (``clipgi render --debug NAME``).

    rgb = tonemap(radiance)                                  # (H, W, 3) uint8 sRGB
    rgb = draw_volumes(rgb, camera, gbuffer, scene, ("indoor",))

Volumes (seed: "Interiors and outdoors", "holes/windows volumes"): every surface pixel inside a volume (a hair
in front of its surface, as the sampler decides it) is tinted with its kind's colour, and the volume's edges are drawn as lines -- full colour where they are in front
of the scene, faded where a surface hides them -- so one sees both which surfaces count as indoors and where
the box stands. Edges of a convex volume come from its planes: the vertices are the points where three planes
meet inside all the others, an edge joins two vertices that share two planes.

NumPy only, on the g-buffer the image was rendered from (positions give the depth test).
"""

from __future__ import annotations

import itertools

import numpy as np

from ..gbuffer import GBuffer
from ..scene.camera import Camera
from ..scene.volumes import VOLUME_KINDS

# view name -> the volume kinds it draws
DEBUG_VIEWS = {"indoor": ("indoor",), "window": ("window",), "volumes": VOLUME_KINDS}
VOLUME_COLOURS = {"indoor": (70, 160, 255), "window": (255, 170, 40)}  # sRGB
SURFACE_TINT = 0.35  # how much of the kind's colour a surface pixel inside a volume takes
HIDDEN_EDGE = 0.35  # ... and an edge behind a surface
SURFACE_PUSH = 0.02  # metres along the normal: a room's inner wall faces lie on its box (its side decides)
EDGE_DEPTH_SLACK = 0.02  # metres (+ 0.5 % of the depth): an edge on a surface still counts as in front
VERTEX_TOLERANCE = 1e-7  # relative to the volume's extent


def polytope_edges(planes: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Vertices (V, 3) and edges [(i, j)] of the convex polytope {x : n_k . x <= d_k} (planes (K, 4))."""
    planes = np.asarray(planes, np.float64)
    n, d = planes[:, :3], planes[:, 3]
    scale = max(1.0, float(np.abs(d).max(initial=0.0)))
    tol = VERTEX_TOLERANCE * scale * 10
    verts, active = [], []
    for tri in itertools.combinations(range(len(planes)), 3):
        a = n[list(tri)]
        if abs(np.linalg.det(a)) < 1e-12:
            continue
        x = np.linalg.solve(a, d[list(tri)])
        if np.all(n @ x <= d + tol):
            on = frozenset(np.flatnonzero(np.abs(n @ x - d) <= tol).tolist())
            for k, v in enumerate(verts):  # the same vertex from another triple (4+ planes meet there)
                if np.linalg.norm(v - x) <= tol:
                    active[k] |= on
                    break
            else:
                verts.append(x)
                active.append(on)
    edges = [(i, j) for i, j in itertools.combinations(range(len(verts)), 2) if len(active[i] & active[j]) >= 2]
    return np.array(verts).reshape(-1, 3), edges


def _project(camera: Camera, points: np.ndarray):
    """Pixel coordinates (x right, y down, pixel centres at + 0.5) and view depth of world points."""
    h = np.c_[points, np.ones(len(points))] @ camera.clip_from_world.T
    w = h[:, 3:4]
    ndc = h[:, :3] / np.where(np.abs(w) > 1e-12, w, 1e-12)
    px = (ndc[:, 0] + 1.0) * 0.5 * camera.width
    py = (1.0 - ndc[:, 1]) * 0.5 * camera.height
    depth = (points - camera.position) @ camera.forward
    return px, py, depth


def _clip_near(a: np.ndarray, b: np.ndarray, camera: Camera):
    """The part of segment a-b in front of the near plane, or None."""
    fa, fb = (a - camera.position) @ camera.forward - camera.near, (b - camera.position) @ camera.forward - camera.near
    if fa <= 0 and fb <= 0:
        return None
    if fa < 0:
        a = a + (b - a) * (fa / (fa - fb))
    elif fb < 0:
        b = b + (a - b) * (fb / (fb - fa))
    return a, b


def draw_volumes(rgb: np.ndarray, camera: Camera, gbuffer: GBuffer, scene, kinds=VOLUME_KINDS) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 with the scene's volumes of ``kinds`` drawn over it (module docstring)."""
    if not isinstance(gbuffer, GBuffer):
        raise ValueError(f"gbuffer must be a clipgi.GBuffer, got {type(gbuffer).__name__}")  # noqa: TRY004
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.shape[:2] != gbuffer.shape:
        raise ValueError(f"rgb must be {gbuffer.shape + (3,)} like the g-buffer, got {img.shape}")
    bad = [k for k in kinds if k not in VOLUME_KINDS]
    if bad:
        raise ValueError(f"volume kinds must be among {VOLUME_KINDS}, got {bad}")
    out = img.astype(np.float32)
    hgt, wid = gbuffer.shape
    mask = gbuffer.mask
    surf_depth = np.where(mask, (gbuffer.position - camera.position) @ camera.forward, np.inf)
    for kind in kinds:
        colour = np.array(VOLUME_COLOURS[kind], np.float32)
        vols = list((scene.indoor_volumes if kind == "indoor" else scene.window_volumes).values())
        for vol in vols:  # surfaces inside: tinted
            inside = np.zeros(mask.shape, bool)
            inside[mask] = vol.contains(gbuffer.world_position()[mask] + SURFACE_PUSH * gbuffer.normal[mask])
            out[inside] += SURFACE_TINT * (colour - out[inside])
        for vol in vols:  # edges: in front full colour, hidden faded
            verts, edges = polytope_edges(vol.planes)
            for i, j in edges:
                seg = _clip_near(verts[i], verts[j], camera)
                if seg is None:
                    continue
                a, b = seg
                (ax, bx), (ay, by), _ = _project(camera, np.stack([a, b]))
                steps = int(min(max(abs(bx - ax), abs(by - ay)) * 2 + 2, 4 * (wid + hgt)))
                t = np.linspace(0.0, 1.0, steps)
                pts = a + (b - a) * t[:, None]
                x, y, depth = _project(camera, pts)
                xi, yi = np.floor(x).astype(int), np.floor(y).astype(int)
                keep = (xi >= 0) & (xi < wid) & (yi >= 0) & (yi < hgt)
                xi, yi, depth = xi[keep], yi[keep], depth[keep]
                front = depth <= surf_depth[yi, xi] * 1.005 + EDGE_DEPTH_SLACK
                out[yi[front], xi[front]] = colour
                hid = ~front
                out[yi[hid], xi[hid]] += HIDDEN_EDGE * (colour - out[yi[hid], xi[hid]])
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)
