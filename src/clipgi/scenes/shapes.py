"""Small closed-solid builders for the built-in scenes (pure NumPy, no kernels).

Every builder returns a :class:`Part`: vertices (N, 3) float32, faces (M, 3) int32 counter-clockwise seen
from outside (front), and per-vertex normals (N, 3) float32. Vertices are split per flat face (each face
has its own corners carrying the face normal) so that every consumer shades solids flat; the solids are
closed once coincident corners are welded (``trimesh.Trimesh(process=True)`` does that), i.e. every edge
is shared by exactly two faces of the same part.

Frames: metres, Y up. Transforms are 4x4 ``world_from_object`` matrices built with :func:`translate`,
:func:`rotate_y`, :func:`scale` and :func:`frame_along`; :meth:`Part.transformed` applies one (normals by
the inverse transpose, winding flipped for mirroring transforms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Tolerance (metres) used to reject degenerate input and near-touching openings.
GEOMETRY_EPS = 1e-6


@dataclass
class Part:
    """A triangle soup with flat normals: vertices (N, 3), faces (M, 3), normals (N, 3)."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray

    @property
    def triangle_count(self) -> int:
        return len(self.faces)

    def transformed(self, world_from_object: np.ndarray) -> Part:
        """This part moved by an affine 4x4 transform (normals by the inverse transpose)."""
        m = np.asarray(world_from_object, np.float64)
        v = self.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        normal_from_object = np.linalg.inv(m[:3, :3]).T
        n = self.normals.astype(np.float64) @ normal_from_object.T
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        f = self.faces
        if np.linalg.det(m[:3, :3]) < 0:  # a mirror turns counter-clockwise into clockwise
            f = f[:, ::-1]
        return Part(v.astype(np.float32), np.ascontiguousarray(f, np.int32), n.astype(np.float32))


def merge(parts) -> Part:
    """One part holding all the given parts (each stays a separate closed solid)."""
    parts = list(parts)
    if not parts:
        return Part(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32), np.zeros((0, 3), np.float32))
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    return Part(
        np.concatenate([p.vertices for p in parts]).astype(np.float32),
        np.concatenate([p.faces + o for p, o in zip(parts, offsets)]).astype(np.int32),
        np.concatenate([p.normals for p in parts]).astype(np.float32),
    )


# -- transforms --------------------------------------------------------------------------------------
def translate(offset) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, np.float64).reshape(3)
    return m


def rotate_y(angle_deg: float) -> np.ndarray:
    """Rotation about +Y by ``angle_deg`` (right-handed: +X turns toward -Z)."""
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    m = np.eye(4)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m


def scale(factors) -> np.ndarray:
    f = np.broadcast_to(np.asarray(factors, np.float64), (3,))
    return np.diag([f[0], f[1], f[2], 1.0])


def frame_along(start_xz, end_xz, y: float = 0.0) -> tuple[np.ndarray, float]:
    """world_from_object for an object laid along the horizontal segment start -> end at height ``y``:
    object +X runs along the segment, +Y stays up, +Z = X x Y (right-handed). Returns (matrix, length)."""
    p0 = np.asarray(start_xz, np.float64).reshape(2)
    p1 = np.asarray(end_xz, np.float64).reshape(2)
    d = np.array([p1[0] - p0[0], 0.0, p1[1] - p0[1]])
    length = float(np.linalg.norm(d))
    if length < GEOMETRY_EPS:
        raise ValueError(f"frame_along: start and end coincide ({start_xz!r})")
    d /= length
    up = np.array([0.0, 1.0, 0.0])
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = d, up, np.cross(d, up)
    m[:3, 3] = (p0[0], y, p0[1])
    return m, length


# -- faces -------------------------------------------------------------------------------------------
class _Builder:
    """Accumulates flat polygons (own corners, one normal each)."""

    def __init__(self):
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.n: list[np.ndarray] = []
        self.count = 0

    def polygon(self, corners, outward, triangles=None):
        """A planar polygon; ``corners`` are reordered so the winding is counter-clockwise seen from the
        side ``outward`` points to. ``triangles`` (K, 3) indexes corners; a fan when None (convex)."""
        p = np.asarray(corners, np.float64)
        outward = np.asarray(outward, np.float64)
        outward = outward / np.linalg.norm(outward)
        k = len(p)
        tri = np.asarray(triangles if triangles is not None else [[0, i, i + 1] for i in range(1, k - 1)])
        # Newell normal of the polygon as given: n = sum (p_i x p_{i+1}) / 2 (area-weighted).
        newell = 0.5 * np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
        if np.dot(newell, outward) < 0:
            tri = tri[:, ::-1]
        self.v.append(p)
        self.n.append(np.broadcast_to(outward, p.shape))
        self.f.append(tri + self.count)
        self.count += k

    def part(self) -> Part:
        return Part(
            np.concatenate(self.v).astype(np.float32),
            np.concatenate(self.f).astype(np.int32),
            np.concatenate(self.n).astype(np.float32),
        )


def box(lo, hi) -> Part:
    """Axis-aligned closed box [lo, hi] (12 triangles, outward normals)."""
    lo = np.asarray(lo, np.float64).reshape(3)
    hi = np.asarray(hi, np.float64).reshape(3)
    if np.any(hi - lo <= GEOMETRY_EPS):
        raise ValueError(f"box: hi must exceed lo on every axis, got lo={lo.tolist()} hi={hi.tolist()}")
    b = _Builder()
    for axis in range(3):
        u, w = (axis + 1) % 3, (axis + 2) % 3
        for side, coord in ((-1.0, lo[axis]), (1.0, hi[axis])):
            corners = []
            for cu, cw in ((lo[u], lo[w]), (hi[u], lo[w]), (hi[u], hi[w]), (lo[u], hi[w])):
                c = np.empty(3)
                c[axis], c[u], c[w] = coord, cu, cw
                corners.append(c)
            normal = np.zeros(3)
            normal[axis] = side
            b.polygon(corners, normal)
    return b.part()


def _check_openings(length: float, height: float, openings) -> list[tuple[float, float, float, float]]:
    out = []
    for k, o in enumerate(openings):
        o = tuple(float(x) for x in np.asarray(o, np.float64).reshape(-1))
        if len(o) != 4:
            raise ValueError(f"opening {k} must be (u0, v0, u1, v1), got {o!r}")
        u0, v0, u1, v1 = o
        if not (u1 - u0 > GEOMETRY_EPS and v1 - v0 > GEOMETRY_EPS):
            raise ValueError(f"opening {k} {o!r} is empty (need u1 > u0 and v1 > v0)")
        if (
            u0 < -GEOMETRY_EPS
            or v0 < -GEOMETRY_EPS
            or u1 > length + GEOMETRY_EPS
            or v1 > height + GEOMETRY_EPS
        ):
            raise ValueError(f"opening {k} {o!r} leaves the wall (0..{length} x 0..{height})")
        for j, p in enumerate(out):  # closures must be disjoint: touching openings make non-manifold edges
            if (
                u0 <= p[2] + GEOMETRY_EPS
                and p[0] <= u1 + GEOMETRY_EPS
                and v0 <= p[3] + GEOMETRY_EPS
                and p[1] <= v1 + GEOMETRY_EPS
            ):
                raise ValueError(f"openings {j} and {k} overlap or touch")
        out.append((max(u0, 0.0), max(v0, 0.0), min(u1, length), min(v1, height)))
    return out


def wall_with_openings(length: float, height: float, thickness: float, openings=()) -> Part:
    """A wall slab as ONE closed solid with rectangular holes (windows, doors) cut through it.

    Object frame: x in [0, length] along the wall, y in [0, height] up, z in [-thickness/2, thickness/2].
    ``openings``: (u0, v0, u1, v1) rectangles in (x, y) wall coordinates, inside the wall and not touching
    each other (a door has v0 = 0). The faces follow a grid through every opening edge: front and back get a
    quad per solid cell, and every edge between a solid cell and a hole (or the outside) gets a side quad
    across the thickness, so the surface is closed and conforming (no T-junctions).
    """
    if not (length > GEOMETRY_EPS and height > GEOMETRY_EPS and thickness > GEOMETRY_EPS):
        raise ValueError(
            f"wall needs positive length, height, thickness; got {length}, {height}, {thickness}"
        )
    ops = _check_openings(length, height, openings)
    xs = np.unique(np.round([0.0, length] + [c for o in ops for c in (o[0], o[2])], 9))
    ys = np.unique(np.round([0.0, height] + [c for o in ops for c in (o[1], o[3])], 9))
    nx, ny = len(xs) - 1, len(ys) - 1
    solid = np.ones((ny + 2, nx + 2), bool)  # padded by one ring of "outside" cells
    solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = False
    cx, cy = 0.5 * (xs[:-1] + xs[1:]), 0.5 * (ys[:-1] + ys[1:])
    for u0, v0, u1, v1 in ops:
        inside = ((cx > u0) & (cx < u1))[None, :] & ((cy > v0) & (cy < v1))[:, None]
        solid[1:-1, 1:-1] &= ~inside
    zf, zb = 0.5 * thickness, -0.5 * thickness
    b = _Builder()
    for i in range(ny):
        for j in range(nx):
            if not solid[i + 1, j + 1]:
                continue
            x0, x1, y0, y1 = xs[j], xs[j + 1], ys[i], ys[i + 1]
            b.polygon([(x0, y0, zf), (x1, y0, zf), (x1, y1, zf), (x0, y1, zf)], (0, 0, 1))
            b.polygon([(x0, y0, zb), (x1, y0, zb), (x1, y1, zb), (x0, y1, zb)], (0, 0, -1))
            if not solid[i + 1, j + 2]:  # +x neighbour empty
                b.polygon([(x1, y0, zb), (x1, y1, zb), (x1, y1, zf), (x1, y0, zf)], (1, 0, 0))
            if not solid[i + 1, j]:
                b.polygon([(x0, y0, zb), (x0, y1, zb), (x0, y1, zf), (x0, y0, zf)], (-1, 0, 0))
            if not solid[i + 2, j + 1]:  # +y neighbour empty
                b.polygon([(x0, y1, zb), (x1, y1, zb), (x1, y1, zf), (x0, y1, zf)], (0, 1, 0))
            if not solid[i, j + 1]:
                b.polygon([(x0, y0, zb), (x1, y0, zb), (x1, y0, zf), (x0, y0, zf)], (0, -1, 0))
    return b.part()


def wall_segment(start_xz, end_xz, y0: float, height: float, thickness: float, openings=()) -> Part:
    """:func:`wall_with_openings` centred on the horizontal segment start -> end, bottom at ``y0``;
    openings are measured from ``start`` along the wall and from ``y0`` up."""
    world_from_wall, length = frame_along(start_xz, end_xz, y0)
    return wall_with_openings(length, height, thickness, openings).transformed(world_from_wall)


def triangulate_polygon(poly2d) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon (K, 2) given counter-clockwise; (K-2, 3) indices."""
    p = np.asarray(poly2d, np.float64)
    area2 = float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    if area2 <= GEOMETRY_EPS:
        raise ValueError("polygon must be simple, non-degenerate and counter-clockwise")
    idx = list(range(len(p)))
    tris = []

    def cross(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(p) ** 2:
            raise ValueError("polygon could not be triangulated (self-intersecting?)")
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b_, c = p[i0], p[i1], p[i2]
            if cross(a, b_, c) <= 0:  # reflex or degenerate corner: not an ear
                continue
            if any(
                cross(a, b_, p[m]) >= 0 and cross(b_, c, p[m]) >= 0 and cross(c, a, p[m]) >= 0
                for m in idx
                if m not in (i0, i1, i2)
            ):
                continue
            tris.append((i0, i1, i2))
            idx.pop(k)
            break
    tris.append(tuple(idx))
    return np.asarray(tris, np.int64)


def prism(poly2d, z0: float, z1: float) -> Part:
    """Extrusion of a simple polygon (K, 2) in the object XY plane from z = z0 to z = z1: a closed solid."""
    p = np.asarray(poly2d, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3:
        raise ValueError(f"prism polygon must be (K>=3, 2), got {p.shape}")
    if not z1 - z0 > GEOMETRY_EPS:
        raise ValueError(f"prism needs z1 > z0, got {z0}, {z1}")
    area2 = float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    if area2 < 0:
        p = p[::-1]
    tri = triangulate_polygon(p)
    b = _Builder()
    b.polygon(np.c_[p, np.full(len(p), z1)], (0, 0, 1), tri)
    b.polygon(np.c_[p, np.full(len(p), z0)], (0, 0, -1), tri)
    for k in range(len(p)):
        a, c = p[k], p[(k + 1) % len(p)]
        edge = c - a
        outward = np.array([edge[1], -edge[0], 0.0])  # right of a counter-clockwise edge = outside
        b.polygon([(a[0], a[1], z0), (c[0], c[1], z0), (c[0], c[1], z1), (a[0], a[1], z1)], outward)
    return b.part()


def gable_roof(
    length: float,
    span: float,
    pitch_deg: float,
    thickness: float,
    overhang: float = 0.3,
    eave_height: float = 0.0,
) -> Part:
    """A pitched (gable) roof as ONE closed slab of ``thickness``: the chevron cross-section extruded
    along object X from -length/2 - overhang to length/2 + overhang, ridge on the X axis.

    ``span`` is the width (along Z) of the walls it covers: the slab's underside passes through the outer
    wall edges (z = +-span/2, y = eave_height) and rises at ``pitch_deg`` to the ridge at
    y = eave_height + span/2 tan(pitch). The eaves overhang by ``overhang`` (measured horizontally).
    """
    if not (0.0 < pitch_deg < 80.0):
        raise ValueError(f"gable_roof pitch_deg must be in (0, 80), got {pitch_deg}")
    if not (length > 0 and span > 0 and thickness > 0 and overhang >= 0):
        raise ValueError("gable_roof needs positive length, span, thickness and overhang >= 0")
    t = math.tan(math.radians(pitch_deg))
    rise = thickness / math.cos(math.radians(pitch_deg))  # vertical offset between underside and top
    half = 0.5 * span + overhang
    eave = eave_height - overhang * t
    ridge = eave_height + 0.5 * span * t
    # Cross-section in (Z, Y), counter-clockwise: underside left -> ridge -> right, then the top back.
    section = [
        (-half, eave),
        (0.0, ridge),
        (half, eave),
        (half, eave + rise),
        (0.0, ridge + rise),
        (-half, eave + rise),
    ]
    # Make the section in the prism's XY plane (x = Z, y = Y), extrude along the prism's Z, then turn the
    # prism so that its Z becomes object X: rotate_y(90) maps (x, y, z) -> (z, y, -x).
    hl = 0.5 * length + overhang
    part = prism(section, -hl, hl)
    return part.transformed(rotate_y(90.0))


def gable_triangle(span: float, pitch_deg: float, thickness: float, base_height: float = 0.0) -> Part:
    """The triangular gable wall under a :func:`gable_roof`: a closed prism, base z in [-span/2, span/2] at
    y = base_height, apex at y = base_height + span/2 tan(pitch), thickness along X centred on x = 0."""
    t = math.tan(math.radians(pitch_deg))
    tri = [(-0.5 * span, base_height), (0.5 * span, base_height), (0.0, base_height + 0.5 * span * t)]
    return prism(tri, -0.5 * thickness, 0.5 * thickness).transformed(rotate_y(90.0))


def cylinder(radius: float, height: float, segments: int = 8) -> Part:
    """Closed circular cylinder (a prism over a regular polygon), base at y = 0, axis +Y."""
    if not (radius > 0 and height > 0 and segments >= 3):
        raise ValueError("cylinder needs radius > 0, height > 0, segments >= 3")
    ang = 2 * np.pi * np.arange(segments) / segments
    poly = np.stack([radius * np.cos(ang), radius * np.sin(ang)], 1)
    # A prism over the polygon in XY along Z, then Z turned into +Y: the rotation about X by -90 deg,
    # (x, y, z) -> (x, z, -y).
    y_from_z = np.eye(4)
    y_from_z[1, 1], y_from_z[1, 2], y_from_z[2, 1], y_from_z[2, 2] = 0.0, 1.0, -1.0, 0.0
    return prism(poly, 0.0, height).transformed(y_from_z)


def cone(radius: float, height: float, segments: int = 8, base: float = 0.0) -> Part:
    """Closed cone, base disc of ``radius`` at y = base, apex at y = base + height (flat-shaded)."""
    if not (radius > 0 and height > 0 and segments >= 3):
        raise ValueError("cone needs radius > 0, height > 0, segments >= 3")
    ang = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(ang), np.full(segments, base), -radius * np.sin(ang)], 1)
    apex = np.array([0.0, base + height, 0.0])
    b = _Builder()
    b.polygon(ring[::-1], (0, -1, 0))
    for k in range(segments):
        a, c = ring[k], ring[(k + 1) % segments]
        n = np.cross(c - a, apex - a)
        b.polygon([a, c, apex], n)
    return b.part()
