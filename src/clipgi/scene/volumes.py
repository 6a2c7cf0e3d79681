"""Window and indoor volumes: convex regions that are not geometry but tell the GI about it (seed:
"Interiors: over-darkening" -- "holes/windows volumes, which won't be filled with voxels ever" -- and
"Interiors and outdoors" -- "convex for indoor volumes").

A volume is a convex polyhedron stored as K half-spaces, the rows (nx, ny, nz, d) of ``planes`` with unit n:

    x inside  <=>  n_k . x <= d_k  for every k          (the boundary counts as inside)

plus its world AABB (``lo``, ``hi``). Three ways to give one:

- an axis-aligned box ``lo``, ``hi`` (6 planes, n = +-axis, d = hi or -lo);
- an oriented box ``center``, ``half_extents``, ``rotation`` (3x3, columns = the box axes in world space):
  n = +-r_a, d = +-r_a . c + e_a; AABB c +- |R| e;
- the convex hull of ``points`` (every point must be a vertex of it: at least 4 points, not coplanar, none
  inside the hull or on one of its faces or edges); the planes are the hull's faces, found by brute force
  over point triples (small point sets: up to MAX_HULL_POINTS).

Pure data (NumPy only). The kernels see a set of volumes as plain arrays (``volume_arrays``): planes (P, 4)
float64, spans (V, 2) int64 [first plane row, plane count] and boxes (V, 6) float64 (lo xyz, hi xyz).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

VOLUME_KINDS = ("window", "indoor")
MAX_HULL_POINTS = 64  # brute-force hull: C(64, 3) = 41,664 candidate planes x 64 points
HULL_TOLERANCE = 1e-6  # relative to the point set's extent: "on a plane" / "coplanar" / "the same point"
ROTATION_TOLERANCE = 1e-6  # |R^T R - I| and |det R - 1| allowed for an oriented box's rotation


@dataclass(frozen=True, eq=False)
class ConvexVolume:
    """A window or indoor volume: ``planes`` (K, 4) (n . x <= d inside, unit n), AABB ``lo``, ``hi`` (3,)."""

    kind: str
    planes: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    name: str = "volume"

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo.copy(), self.hi.copy()

    def contains(self, points) -> np.ndarray:
        """(N,) bool: which of the (N, 3) world points lie inside (NumPy; the kernels use
        clipgi.voxels.windows)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        return np.all(p @ self.planes[:, :3].T <= self.planes[:, 3], axis=1)


def _vector3(v, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers (x, y, z), got {v!r}") from None
    if a.shape != (3,):
        raise ValueError(f"{name} must be 3 numbers (x, y, z), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or Inf: {a.tolist()}")
    return a


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, np.float64)
    a.flags.writeable = False
    return a


def _make(kind: str, planes: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str) -> ConvexVolume:
    if kind not in VOLUME_KINDS:
        raise ValueError(f"volume kind must be one of {VOLUME_KINDS}, got {kind!r}")
    return ConvexVolume(kind, _frozen(planes), _frozen(lo), _frozen(hi), str(name))


def box_volume(kind: str, lo, hi, name: str = "volume") -> ConvexVolume:
    """Axis-aligned box [lo, hi]; lo < hi on every axis."""
    lo, hi = _vector3(lo, "lo"), _vector3(hi, "hi")
    if np.any(lo >= hi):
        axes = "".join("xyz"[a] for a in np.flatnonzero(lo >= hi))
        raise ValueError(f"lo must be below hi on every axis (not on {axes}): lo={lo.tolist()} hi={hi.tolist()}")
    eye = np.eye(3)
    planes = np.concatenate([np.c_[eye, hi], np.c_[-eye, -lo]])
    return _make(kind, planes, lo, hi, name)


def oriented_box_volume(kind: str, center, half_extents, rotation, name: str = "volume") -> ConvexVolume:
    """Box of ``half_extents`` (> 0) about ``center``, axes = the columns of the proper rotation ``rotation``."""
    c = _vector3(center, "center")
    e = _vector3(half_extents, "half_extents")
    if np.any(e <= 0):
        raise ValueError(f"half_extents must be > 0 on every axis, got {e.tolist()}")
    try:
        r = np.asarray(rotation, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"rotation must be a 3x3 matrix of numbers, got {rotation!r}") from None
    if r.shape != (3, 3):
        raise ValueError(f"rotation must be a 3x3 matrix, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ValueError("rotation contains NaN or Inf")
    if np.abs(r.T @ r - np.eye(3)).max() > ROTATION_TOLERANCE or abs(np.linalg.det(r) - 1.0) > ROTATION_TOLERANCE:
        raise ValueError("rotation must be a proper rotation (orthonormal columns, determinant +1)")
    axes = r.T  # row a = box axis a in world space
    ac = axes @ c
    planes = np.concatenate([np.c_[axes, ac + e], np.c_[-axes, -ac + e]])
    reach = np.abs(r) @ e
    return _make(kind, planes, c - reach, c + reach, name)


def hull_planes(points, strict: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Faces of the convex hull of (N, 3) ``points`` as (K, 4) planes, and the points that are its vertices.

    A candidate plane through three points is a face when every point lies on its inner side (within
    HULL_TOLERANCE x extent); a point is a vertex when the faces it lies on have normals spanning 3D (a
    corner). ``strict``: every point must be a vertex (ValueError naming ``points`` otherwise); else the
    others are dropped."""
    try:
        p = np.asarray(points, np.float64)
    except (TypeError, ValueError):
        raise ValueError("points must be numbers of shape (N, 3)") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or Inf")
    extent = float(np.max(p.max(axis=0) - p.min(axis=0))) if len(p) else 0.0
    tol = HULL_TOLERANCE * max(extent, 1e-12)
    # the same point twice is one vertex (meshes repeat corners per face); strict input must not repeat them
    key = np.round(p / tol)
    _, first = np.unique(key, axis=0, return_index=True)
    if strict and len(first) != len(p):
        raise ValueError(f"points repeat a point ({len(p) - len(first)} duplicates); give each vertex once")
    p = p[np.sort(first)]
    if len(p) < 4:
        raise ValueError(f"points must hold at least 4 distinct points spanning a volume, got {len(p)}")
    if len(p) > MAX_HULL_POINTS:
        raise ValueError(f"points: at most {MAX_HULL_POINTS} hull vertices, got {len(p)}")
    centred = p - p.mean(axis=0)
    if np.linalg.svd(centred, compute_uv=False)[-1] <= tol * np.sqrt(len(p)):
        raise ValueError("points are coplanar (or collinear): they bound no volume")
    tri = np.array(list(itertools.combinations(range(len(p)), 3)))
    n = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    ln = np.linalg.norm(n, axis=1)
    keep = ln > tol * extent
    n = n[keep] / ln[keep, None]
    d = np.einsum("ij,ij->i", n, p[tri[keep, 0]])
    s = p @ n.T - d  # (N, T) signed distances
    below, above = np.all(s <= tol, axis=0), np.all(s >= -tol, axis=0)
    planes = np.concatenate([np.c_[n[below], d[below]], np.c_[-n[above], -d[above]]])
    kept: list[np.ndarray] = []  # coplanar triples give the same face several times: keep one
    for q in planes:
        if not any(np.abs(q[:3] - k[:3]).max() <= HULL_TOLERANCE and abs(q[3] - k[3]) <= tol for k in kept):
            kept.append(q)
    planes = np.array(kept)
    on = np.abs(p @ planes[:, :3].T - planes[:, 3]) <= tol  # (N, K): point i lies on face k
    corner = np.array([np.linalg.matrix_rank(planes[on[i], :3], tol=1e-6) == 3 if on[i].sum() >= 3 else False
                       for i in range(len(p))])
    if strict and not corner.all():
        bad = p[~corner]
        raise ValueError(f"points are not all vertices of their convex hull: {len(bad)} lie inside it or on a "
                         f"face or edge (first {bad[0].tolist()}); a hull volume takes its corners only")
    return planes, p[corner]


def hull_volume(kind: str, points, name: str = "volume", strict: bool = True) -> ConvexVolume:
    """The convex hull of ``points`` (see hull_planes); AABB = the box of all the points (the vertices' box,
    and never smaller when rounding left a corner out of the vertices)."""
    planes, _ = hull_planes(points, strict)
    p = np.asarray(points, np.float64)
    return _make(kind, planes, p.min(axis=0), p.max(axis=0), name)


def convex_volume(kind: str, lo=None, hi=None, *, center=None, half_extents=None, rotation=None, points=None,
                  name: str = "volume") -> ConvexVolume:
    """One volume from exactly one of: (lo, hi) | (center, half_extents[, rotation = identity]) | points."""
    forms = {"lo/hi": lo is not None or hi is not None,
             "center/half_extents/rotation": center is not None or half_extents is not None or rotation is not None,
             "points": points is not None}
    given = [k for k, v in forms.items() if v]
    if len(given) != 1:
        raise ValueError(f"give exactly one of lo/hi, center/half_extents/rotation or points (got {given or 'none'})")
    if forms["lo/hi"]:
        if lo is None or hi is None:
            raise ValueError(f"{'lo' if lo is None else 'hi'} is missing: an axis-aligned box needs lo and hi")
        return box_volume(kind, lo, hi, name)
    if forms["points"]:
        return hull_volume(kind, points, name)
    if center is None or half_extents is None:
        raise ValueError(f"{'center' if center is None else 'half_extents'} is missing: an oriented box needs "
                         "center and half_extents (rotation defaults to the identity)")
    return oriented_box_volume(kind, center, half_extents, np.eye(3) if rotation is None else rotation, name)


def volume_arrays(volumes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel arrays of a sequence of volumes: planes (P, 4) float64, spans (V, 2) int64 [start, count],
    boxes (V, 6) float64 (lo, hi) -- all contiguous, empty (0 rows) for no volumes."""
    volumes = list(volumes)
    if not volumes:
        return np.zeros((0, 4)), np.zeros((0, 2), np.int64), np.zeros((0, 6))
    counts = np.array([len(v.planes) for v in volumes], np.int64)
    spans = np.c_[np.concatenate([[0], np.cumsum(counts)[:-1]]), counts].astype(np.int64)
    planes = np.ascontiguousarray(np.concatenate([v.planes for v in volumes]), np.float64)
    boxes = np.ascontiguousarray([np.concatenate([v.lo, v.hi]) for v in volumes], np.float64)
    return planes, np.ascontiguousarray(spans), boxes
