"""Triangle meshes and instances (pure data)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SceneError
from ..validation import check_int
from .material import Material


@dataclass(eq=False)
class Mesh:
    """An indexed triangle mesh with one material.

    vertices: (N, 3) float32 metres; faces: (M, 3) int32 counter-clockwise = front;
    normals: optional (N, 3) float32 per-vertex shading normals; uvs: optional (N, 2) float32.
    ``transform`` places the mesh itself in the world (4x4 world_from_object); instances add copies.
    Construction validates (shapes, finite values, index range) and raises SceneError.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: Material = field(default_factory=Material)
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    name: str = "mesh"
    transform: np.ndarray | None = None

    def __post_init__(self):
        try:
            v = np.asarray(self.vertices, dtype=np.float32)
        except (TypeError, ValueError):
            raise SceneError(f"mesh {self.name!r}: vertices must be numbers of shape (N, 3)") from None
        try:
            f = np.asarray(self.faces)
        except (TypeError, ValueError):
            raise SceneError(f"mesh {self.name!r}: faces must be integers of shape (M, 3)") from None
        if v.ndim != 2 or v.shape[1] != 3:
            raise SceneError(f"mesh {self.name!r}: vertices must be (N, 3), got {np.shape(self.vertices)}")
        if f.size == 0:
            f = f.reshape(0, 3)
        if f.ndim != 2 or f.shape[1] != 3:
            raise SceneError(f"mesh {self.name!r}: faces must be (M, 3), got {np.shape(self.faces)}")
        if not np.issubdtype(f.dtype, np.integer) and (
                f.dtype.kind not in "fb" or not np.all(np.isfinite(f)) or np.any(f != np.round(f))):
            raise SceneError(f"mesh {self.name!r}: faces must be integer vertex indices")
        f = f.astype(np.int64)
        if f.size and f.max() >= np.iinfo(np.int32).max:
            raise SceneError(f"mesh {self.name!r}: faces hold vertex index {int(f.max())}, beyond int32")
        if not np.all(np.isfinite(v)):
            bad = int(np.argwhere(~np.isfinite(v).all(axis=1))[0, 0])
            raise SceneError(f"mesh {self.name!r}: vertices: vertex {bad} is not finite (NaN or Inf)")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            k = int(np.argwhere((f < 0) | (f >= len(v)))[0, 0])
            raise SceneError(
                f"mesh {self.name!r}: faces: face {k} refers to vertex {int(f[k][(f[k] < 0) | (f[k] >= len(v))][0])}, "
                f"but there are {len(v)} vertices")
        self.vertices = np.ascontiguousarray(v)
        self.faces = np.ascontiguousarray(f.astype(np.int32))
        if self.normals is not None:
            n = np.asarray(self.normals, dtype=np.float32)
            if n.shape != v.shape or not np.all(np.isfinite(n)):
                raise SceneError(f"mesh {self.name!r}: normals must be finite and (N, 3) like the vertices")
            self.normals = np.ascontiguousarray(n)
        if self.uvs is not None:
            uv = np.asarray(self.uvs, dtype=np.float32)
            if uv.shape != (len(v), 2) or not np.all(np.isfinite(uv)):
                raise SceneError(f"mesh {self.name!r}: uvs must be finite and (N, 2)")
            self.uvs = np.ascontiguousarray(uv)
        self.transform = check_transform(self.transform, f"mesh {self.name!r}")

    @property
    def triangle_count(self) -> int:
        return len(self.faces)

    def face_normals(self) -> np.ndarray:
        """Unit geometric normals (M, 3) in object space (zero for degenerate faces)."""
        p = self.vertices.astype(np.float64)
        n = np.cross(p[self.faces[:, 1]] - p[self.faces[:, 0]], p[self.faces[:, 2]] - p[self.faces[:, 0]])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        return (n / np.where(ln > 0, ln, 1.0)).astype(np.float32)

    def object_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        if len(self.vertices) == 0:
            return np.zeros(3), np.zeros(3)
        return self.vertices.min(axis=0).astype(np.float64), self.vertices.max(axis=0).astype(np.float64)


def check_transform(m, what: str) -> np.ndarray:
    """A 4x4 finite affine matrix (float64), identity when None."""
    if m is None:
        return np.eye(4)
    a = np.asarray(m, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise SceneError(f"{what}: transform must be a finite 4x4 matrix, got shape {a.shape}")
    if not np.allclose(a[3], [0, 0, 0, 1]):
        raise SceneError(f"{what}: transform must be affine (last row 0 0 0 1)")
    return a


def normal_matrix(linear) -> np.ndarray:
    """The matrix that carries normals under the 3x3 ``linear``: its inverse transpose up to a positive factor,
    i.e. the cofactor matrix times sign(det). Finite for a singular matrix too (a mesh scaled to 0 on an axis,
    e.g. to hide it, where the inverse does not exist; its triangles are degenerate then)."""
    a = np.asarray(linear, np.float64)
    cof = np.stack([np.cross(a[1], a[2]), np.cross(a[2], a[0]), np.cross(a[0], a[1])])
    return -cof if np.linalg.det(a) < 0 else cof


def transform_bounds(lo: np.ndarray, hi: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World AABB of an object AABB under the affine transform m."""
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    w = corners @ m.T
    return w[:, :3].min(axis=0), w[:, :3].max(axis=0)


@dataclass(eq=False)
class Instance:
    """Another copy of a mesh, placed by ``transform`` (4x4 world_from_object)."""

    mesh_id: int
    transform: np.ndarray

    def __post_init__(self):
        self.mesh_id = check_int(self.mesh_id, "mesh_id", lo=0)
        self.transform = check_transform(self.transform, f"instance of mesh {self.mesh_id}")
