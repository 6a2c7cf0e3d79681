"""The scene's triangles as flat arrays for the voxelization kernels.

``SceneGeometry(scene)`` keeps, between frames:
- a table of every draw item's world AABB (rebuilt, vectorised per mesh, only when ``scene.revision``
  changes), so a query culls items with one NumPy comparison -- no per-item Python work for the items
  that miss the box;
- an LRU cache of per-item world-space triangles keyed by object id and checked against (mesh, transform),
  so scrolling re-uses what the previous frames transformed. Cache misses are transformed in one batch per
  mesh (``einsum`` over the instances), never triangle by triangle in Python;
- a material table and one packed texture atlas of every base-colour texture (box-downsampled to at most
  ``config.voxel_texture_max_size`` texels a side: voxels are far coarser than texels).

``gather(lo, hi)`` returns a ``TriangleSet`` of the world triangles overlapping the box [lo, hi]
(per-item bounds first, then per-triangle bounds). The scene's instance sets (clipgi.scene.instance_set) are
not items: each set's chunk index gives the copies whose box overlaps [lo, hi], and only those are placed
(in batches of SET_GATHER_BATCH copies, not cached: a set's copies are cheap to place and far too many to
keep) -- a clipmap slab near the camera reads the copies near it, never the whole world.
``last_set_hits`` says which copies the last gather placed (set id -> stored indices), ``set_copies_gathered``
counts them over the geometry's life.

Diffuse albedo source per triangle = material base colour x (1 - metalness), times the texture's RGB at the
sample point when the material has a texture (per-vertex UVs, atlas index). Coverage = material opacity;
with an alpha cutoff, texels below it are holes (coverage 0), otherwise texel alpha multiplies opacity.

Weathered surfaces (scene.surface_params: wetness, snow, autumn foliage, clipgi.scene.surface): each material
row is scaled by the rule's ratio at the material's mean albedo (a texture keeps its pattern), and ``gather``
appends a snowy copy of every row, which the triangles whose world normal is flat enough point to (snow covers
the texture: no texture on those rows, except on cut-out materials, whose alpha still cuts the holes).
"""

from __future__ import annotations

from collections import OrderedDict, defaultdict
from dataclasses import dataclass

import numpy as np

NO_TEXTURE = -1
NO_CUTOFF = -1.0
SET_GATHER_BATCH = 4096  # instance-set copies placed per batch (bounds the temporary (K, T, 3, 3) array)


@dataclass
class TriangleSet:
    """World-space triangles and what the voxelizer needs to know about their surfaces."""

    vertices: np.ndarray  # (T, 3, 3) float64 world positions
    material: np.ndarray  # (T,) int32 index into the material table
    uvs: np.ndarray  # (T, 3, 2) float32 (zeros when the mesh has none)
    mat_albedo: np.ndarray  # (M, 3) float32 base colour x (1 - metalness)
    mat_emission: np.ndarray  # (M, 3) float32 W/(m^2 sr)
    mat_opacity: np.ndarray  # (M,) float32
    mat_cutoff: np.ndarray  # (M,) float32, NO_CUTOFF when none
    mat_texture: np.ndarray  # (M,) int32 atlas index, NO_TEXTURE when none
    tex_pixels: np.ndarray  # flat float32 RGBA of all textures
    tex_offsets: np.ndarray  # (K,) int64 start (in floats) of texture k
    tex_sizes: np.ndarray  # (K, 2) int64 (height, width)

    @property
    def count(self) -> int:
        return int(self.vertices.shape[0])


def downsample_texture(rgba: np.ndarray, max_size: int) -> np.ndarray:
    """Box-filter an (H, W, 4) image by integer factors until both sides are <= max_size."""
    img = np.asarray(rgba, np.float32)
    while max(img.shape[0], img.shape[1]) > max_size:
        h2, w2 = max(img.shape[0] // 2, 1), max(img.shape[1] // 2, 1)
        fy, fx = img.shape[0] // h2, img.shape[1] // w2
        img = img[:h2 * fy, :w2 * fx].reshape(h2, fy, w2, fx, 4).mean(axis=(1, 3))
    return np.ascontiguousarray(img, np.float32)


class _Item:
    __slots__ = ("mesh", "object_id", "transform")

    def __init__(self, object_id, mesh, transform):
        self.object_id, self.mesh, self.transform = object_id, mesh, transform


class SceneGeometry:
    """Culling tables and caches over one Scene (see the module docstring)."""

    def __init__(self, scene, texture_max_size: int = 256, cache_triangles: int = 4_000_000):
        self.scene = scene
        self.texture_max_size = int(texture_max_size)
        self.cache_triangles = int(cache_triangles)
        self._revision = None
        self._items: list[_Item] = []
        self._lo = np.zeros((0, 3))
        self._hi = np.zeros((0, 3))
        self._cache: OrderedDict[int, tuple] = OrderedDict()  # object_id -> (mesh, transform, tris, lo, hi)
        self._cached_tris = 0
        self._mesh_tris: dict[int, tuple] = {}  # id(mesh) -> (mesh, object tris (T,3,3), uvs (T,3,2))
        self._materials: dict[int, int] = {}
        self._material_list = []
        self._textures: dict[int, int] = {}
        self._tex_chunks: list[np.ndarray] = []
        self._tex_sizes: list[tuple[int, int]] = []
        self._mat_arrays = None
        self._hm_materials: dict[int, tuple] = {}  # id(heightmap) -> (heightmap, Material)
        self._weathered = None  # (surface params bytes, material count, weathered tables): see _weathered_tables
        self.last_set_hits: dict[int, np.ndarray] = {}  # instance set id -> stored copies the last gather placed
        self.set_copies_gathered = 0

    # -- tables ---------------------------------------------------------------------------------
    def sync(self) -> None:
        """Rebuild the item bounds table if the scene changed since the last call."""
        if self._revision == self.scene.revision:
            return
        self._revision = self.scene.revision
        items = [_Item(d.object_id, d.mesh, np.asarray(d.world_from_object, np.float64))
                 for d in self.scene.draw_items() if d.mesh.triangle_count]
        self._items = items
        n = len(items)
        lo, hi = np.zeros((n, 3)), np.zeros((n, 3))
        groups = defaultdict(list)
        for k, it in enumerate(items):
            groups[id(it.mesh)].append(k)
        for ks in groups.values():
            ks = np.asarray(ks)
            olo, ohi = items[ks[0]].mesh.object_bounds()
            corners = np.array([[x, y, z, 1.0] for x in (olo[0], ohi[0]) for y in (olo[1], ohi[1])
                                for z in (olo[2], ohi[2])])
            m = np.stack([items[k].transform for k in ks])  # (K, 4, 4)
            w = np.einsum("kij,cj->kci", m, corners)[..., :3]  # (K, 8, 3)
            lo[ks], hi[ks] = w.min(axis=1), w.max(axis=1)
        self._lo, self._hi = lo, hi
        for it in items:
            self._material_index(it.mesh.material)
        live = {it.object_id for it in items}
        for oid in [k for k in self._cache if k not in live]:
            self._evict(oid)

    def _material_index(self, mat) -> int:
        k = self._materials.get(id(mat))
        if k is None:
            k = len(self._material_list)
            self._materials[id(mat)] = k
            self._material_list.append(mat)
            if mat.base_color_texture is not None:
                self._texture_index(mat.base_color_texture)
            self._mat_arrays = None
        return k

    def _texture_index(self, tex) -> int:
        k = self._textures.get(id(tex))
        if k is None:
            k = len(self._tex_chunks)
            self._textures[id(tex)] = k
            img = downsample_texture(tex.rgba, self.texture_max_size)
            self._tex_chunks.append(img.reshape(-1))
            self._tex_sizes.append(img.shape[:2])
        return k

    def material_arrays(self):
        if self._mat_arrays is None:
            mats = self._material_list
            alb = np.array([np.asarray(m.base_color) * (1.0 - m.metalness) for m in mats], np.float32).reshape(-1, 3)
            emi = np.array([m.emission for m in mats], np.float32).reshape(-1, 3)
            opa = np.array([m.opacity for m in mats], np.float32).reshape(-1)
            cut = np.array([NO_CUTOFF if m.alpha_cutoff is None else m.alpha_cutoff for m in mats],
                           np.float32).reshape(-1)
            tex = np.array([NO_TEXTURE if m.base_color_texture is None else self._textures[id(m.base_color_texture)]
                            for m in mats], np.int32).reshape(-1)
            sizes = np.array(self._tex_sizes, np.int64).reshape(-1, 2)
            offsets = np.zeros(len(sizes), np.int64)
            if len(sizes):
                offsets[1:] = np.cumsum(sizes[:, 0] * sizes[:, 1] * 4)[:-1]
            pixels = np.concatenate(self._tex_chunks) if self._tex_chunks else np.zeros(4, np.float32)
            self._mat_arrays = (alb, emi, opa, cut, tex, pixels, offsets, sizes)
        return self._mat_arrays

    def _weathered_tables(self, params):
        """(albedo, emission, opacity, cutoff, texture) material tables of 2 M rows under the weathered-surface
        rule ``params`` (module docstring): rows M + m are material m snowed on. Kept until the rule or the
        material table changes."""
        from ..scene.surface import P_SNOW, weathered_albedo

        mats = self._material_list
        key = (params.tobytes(), len(mats))
        if self._weathered is not None and self._weathered[0] == key:
            return self._weathered[1]
        alb, emi, opa, cut, tex = self.material_arrays()[:5]
        tex_mean = np.array([np.ones(3) if m.base_color_texture is None else m.base_color_texture.mean_rgb[:3]
                             for m in mats], np.float64).reshape(-1, 3)
        foliage = np.array([bool(getattr(m, "foliage", False)) for m in mats], bool)
        mean = alb.astype(np.float64) * tex_mean
        plain = weathered_albedo(mean, -np.inf, foliage, params)
        ratio = np.where(mean > 1e-6, plain / np.maximum(mean, 1e-6), 0.0)
        rows = np.where(tex_mean > 1e-6, alb * ratio, plain)  # untextured rows: the rule's value itself
        snowy = weathered_albedo(mean, np.inf if params[P_SNOW] > 0 else -np.inf, foliage, params)
        keep_tex = (tex != NO_TEXTURE) & (cut != NO_CUTOFF)  # cut-out materials keep their holes
        snowy_rows = np.where(keep_tex[:, None], snowy / np.maximum(tex_mean, 1e-6), snowy)
        out = (np.concatenate([rows, snowy_rows]).astype(np.float32), np.concatenate([emi, emi]),
               np.concatenate([opa, opa]), np.concatenate([cut, cut]),
               np.concatenate([tex, np.where(keep_tex, tex, NO_TEXTURE).astype(np.int32)]))
        self._weathered = (key, out)
        return out

    # -- triangles ------------------------------------------------------------------------------
    def _object_tris(self, mesh):
        e = self._mesh_tris.get(id(mesh))
        if e is None or e[0] is not mesh:
            tris = mesh.vertices.astype(np.float64)[mesh.faces]
            uvs = (mesh.uvs[mesh.faces] if mesh.uvs is not None
                   else np.zeros((mesh.triangle_count, 3, 2), np.float32))
            e = (mesh, tris, np.ascontiguousarray(uvs, np.float32))
            self._mesh_tris[id(mesh)] = e
        return e

    def _evict(self, oid):
        e = self._cache.pop(oid, None)
        if e is not None:
            self._cached_tris -= len(e[2])

    def _world_tris(self, ks):
        """World triangles (tris, tri_lo, tri_hi, uvs, material) for item indices ks, cached."""
        out = {}
        misses = defaultdict(list)
        for k in ks:
            it = self._items[k]
            e = self._cache.get(it.object_id)
            if e is not None and e[0] is it.mesh and np.array_equal(e[1], it.transform):
                self._cache.move_to_end(it.object_id)
                out[k] = e
            else:
                misses[id(it.mesh)].append(k)
        for group in misses.values():
            mesh = self._items[group[0]].mesh
            _, otris, uvs = self._object_tris(mesh)
            m = np.stack([self._items[k].transform for k in group])  # (K,4,4)
            w = np.einsum("kij,tvj->ktvi", m[:, :3, :3], otris) + m[:, None, None, :3, 3]
            for j, k in enumerate(group):
                it = self._items[k]
                tris = np.ascontiguousarray(w[j])
                e = (it.mesh, it.transform.copy(), tris, tris.min(axis=1), tris.max(axis=1), uvs,
                     self._material_index(it.mesh.material))
                self._evict(it.object_id)
                self._cache[it.object_id] = e
                self._cached_tris += len(tris)
                out[k] = e
        while self._cached_tris > self.cache_triangles and len(self._cache) > 1:
            self._evict(next(iter(self._cache)))
        return [out[k] for k in ks]

    def gather(self, lo, hi, include_heightmaps: bool = False) -> TriangleSet:
        """World triangles whose bounds overlap the box [lo, hi] (metres)."""
        self.sync()
        lo = np.asarray(lo, np.float64).reshape(3)
        hi = np.asarray(hi, np.float64).reshape(3)
        parts_t, parts_uv, parts_m = [], [], []
        if len(self._items):
            hit = np.nonzero(np.all((self._hi >= lo) & (self._lo <= hi), axis=1))[0]
            for e in self._world_tris(hit):
                tris, tlo, thi, uvs, mat = e[2], e[3], e[4], e[5], e[6]
                sel = np.all((thi >= lo) & (tlo <= hi), axis=1)
                if sel.any():
                    parts_t.append(tris[sel])
                    parts_uv.append(uvs[sel])
                    parts_m.append(np.full(int(sel.sum()), mat, np.int32))
        self.last_set_hits = {}
        for sid, iset in self.scene.instance_sets.items():
            idx = iset.query(lo, hi)
            self.last_set_hits[sid] = idx
            self.set_copies_gathered += len(idx)
            if not len(idx) or not iset.mesh.triangle_count:
                continue
            _, otris, ouvs = self._object_tris(iset.mesh)
            mat = self._material_index(iset.mesh.material)
            for b in range(0, len(idx), SET_GATHER_BATCH):
                part = idx[b:b + SET_GATHER_BATCH]
                tris = iset.world_triangles(part, otris)
                sel = np.all((tris.max(axis=1) >= lo) & (tris.min(axis=1) <= hi), axis=1)
                if sel.any():
                    parts_t.append(tris[sel])
                    parts_uv.append(np.broadcast_to(ouvs, (len(part),) + ouvs.shape).reshape(-1, 3, 2)[sel])
                    parts_m.append(np.full(int(sel.sum()), mat, np.int32))
        if include_heightmaps:
            for hm in self.scene.heightmaps.values():
                hlo, hhi = hm.bounds
                if np.any(hhi < lo) or np.any(hlo > hi):
                    continue
                v, f, uv = hm.to_mesh_arrays()
                tris = v.astype(np.float64)[f]
                sel = np.all((tris.max(axis=1) >= lo) & (tris.min(axis=1) <= hi), axis=1)
                parts_t.append(tris[sel])
                parts_uv.append(uv[f][sel])
                e = self._hm_materials.get(id(hm))
                if e is None or e[0] is not hm:
                    e = self._hm_materials[id(hm)] = (hm, hm.material())
                parts_m.append(np.full(int(sel.sum()), self._material_index(e[1]), np.int32))
        alb, emi, opa, cut, tex, pixels, offsets, sizes = self.material_arrays()
        if parts_t:
            verts = np.ascontiguousarray(np.concatenate(parts_t))
            uvs = np.ascontiguousarray(np.concatenate(parts_uv), np.float32)
            mats = np.ascontiguousarray(np.concatenate(parts_m))
        else:
            verts, uvs, mats = np.zeros((0, 3, 3)), np.zeros((0, 3, 2), np.float32), np.zeros(0, np.int32)
        params = getattr(self.scene, "surface_params", None)
        if params is not None and len(alb):
            from ..scene.surface import P_SNOW, P_SNOW_COS

            n_mat = len(alb)
            alb, emi, opa, cut, tex = self._weathered_tables(params)
            if params[P_SNOW] > 0.0 and len(mats):
                nrm = np.cross(verts[:, 1] - verts[:, 0], verts[:, 2] - verts[:, 0])
                ln = np.linalg.norm(nrm, axis=1)
                ny = nrm[:, 1] / np.where(ln > 0.0, ln, 1.0)
                mats = np.ascontiguousarray(np.where(ny > params[P_SNOW_COS], mats + n_mat, mats).astype(np.int32))
        if len(alb) == 0:  # kernels want at least one row
            alb, emi = np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32)
            opa, cut, tex = np.ones(1, np.float32), np.full(1, NO_CUTOFF, np.float32), np.full(1, NO_TEXTURE, np.int32)
        return TriangleSet(verts, mats, uvs, alb, emi, opa, cut, tex, pixels, offsets, sizes)
