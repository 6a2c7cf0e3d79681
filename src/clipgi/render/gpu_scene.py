"""GPU copies of a scene's geometry and textures, kept in sync incrementally.

Per mesh: one interleaved vertex buffer (position, normal, uv), one index buffer, and one per-instance
buffer holding every placed copy (the mesh itself plus its instances): world_from_object (column-major
mat4), the normal matrix (inverse transpose of its 3x3, column-major mat3), det(3x3) (mirrored
transforms flip the winding) and the object id. All copies of a mesh are drawn with one instanced call.

Syncing reads ``scene.changes_since(revision)``: geometry is uploaded only for meshes / heightmaps that
were added (or replaced); a moved or added / removed instance re-uploads only that mesh's small instance
buffer. Transforms edited in place must be reported with ``scene.mark_moved(id)``; materials are plain
uniforms read every frame, so editing them needs nothing.

Instance sets (clipgi.scene.instance_set: a million copies of a mesh as arrays) are one batch each, **streamed
by chunk**: the vertex / index buffers hold the mesh and its LOD mesh, the instance buffer has room for every copy
in the set's chunk order (so a chunk is one contiguous range: one indirect draw command with a base instance),
and a chunk's records are computed and written only when a frame first needs it (:class:`ChunkStream`,
``Renderer._drawset``), so chunks the camera never nears cost neither the records' compute nor their upload.

Far from the world origin the instance records hold ``translate(-origin) @ world_from_object`` (``set_origin``,
the renderer's render origin, on a 128 m grid): the vertex shader's float32 positions are then relative to it and
keep their millimetres, where float32 world positions at 1e6 m are 6 cm steps. Each change of the origin
re-uploads the (small) instance buffers; frustum culling keeps the world boxes.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import moderngl
import numpy as np

from ..scene.heightmap import Heightmap, terrain_lods
from ..scene.material import Material
from ..scene.mesh import Mesh
from ..scene.texture import Texture

VERTEX_FORMAT = "3f 3f 2f"
VERTEX_ATTRIBUTES = ("in_position", "in_normal", "in_uv")
INSTANCE_FORMAT = "16f 9f 1f 1i /i"
INSTANCE_ATTRIBUTES = ("in_world_from_object", "in_normal_matrix", "in_det", "in_id")
INSTANCE_DTYPE = np.dtype([("world_from_object", "<f4", 16), ("normal_matrix", "<f4", 9), ("det", "<f4"),
                           ("id", "<i4")])
# terrain LOD strides (clipgi.render.culling): a heightmap wider than LARGE_TERRAIN_SAMPLES (the 8 km Puget
# Sound map: 1025) also gets strides 8 and 16 for its far chunks (1 km and 2 km away at 7.8 m cells)
TERRAIN_STRIDES = (1, 2, 4)
LARGE_TERRAIN_STRIDES = (1, 2, 4, 8, 16)
LARGE_TERRAIN_SAMPLES = 512
HALF_FLOAT_TEXELS = 1 << 20  # textures above this many texels are stored as 16-bit floats on the GPU


def instance_records(items: list[tuple[int, np.ndarray]], origin=None) -> np.ndarray:
    """Per-instance records for (object_id, world_from_object 4x4) pairs (vectorised over instances); origin:
    (3,) metres subtracted from the translations in float64 (the render origin), None: world."""
    if not items:
        return np.zeros(0, INSTANCE_DTYPE)
    return matrix_records(np.stack([np.asarray(t, np.float64) for _, t in items]), [oid for oid, _ in items], origin)


def matrix_records(m: np.ndarray, ids, origin=None) -> np.ndarray:
    """instance_records for (K, 4, 4) world_from_object matrices ``m`` and their object ids (K,) or one id."""
    rec = np.zeros(len(m), INSTANCE_DTYPE)
    if not len(m):
        return rec
    m = np.array(m, np.float64)
    if origin is not None:
        m[:, :3, 3] -= np.asarray(origin, np.float64)
    a = m[:, :3, :3]
    det = np.linalg.det(a)
    ok = np.abs(det) > 1e-30
    nm = np.broadcast_to(np.eye(3), a.shape).copy()
    nm[ok] = np.transpose(np.linalg.inv(a[ok]), (0, 2, 1))  # normals transform by the inverse transpose
    rec["world_from_object"] = np.transpose(m, (0, 2, 1)).reshape(-1, 16)  # column-major for GLSL
    rec["normal_matrix"] = np.transpose(nm, (0, 2, 1)).reshape(-1, 9)
    rec["det"] = np.where(det >= 0, 1.0, -1.0)
    rec["id"] = ids
    return rec


def heightmap_vertex_normals(hm: Heightmap) -> np.ndarray:
    """Unit normals of the height field: n = normalize(-dh/dx, 1, -dh/dz) from central differences."""
    dh_dz, dh_dx = np.gradient(hm.heights.astype(np.float64), hm.cell_size)
    n = np.stack([-dh_dx, np.ones_like(dh_dx), -dh_dz], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n.reshape(-1, 3).astype(np.float32)


@dataclass
class Batch:
    """One mesh (or heightmap) on the GPU and all its placed copies."""

    key: tuple  # ("mesh", id) or ("heightmap", id)
    source: object  # the Mesh / Heightmap object uploaded (identity tells a replaced one)
    material: Material
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    index_count: int
    has_normals: bool
    has_uvs: bool
    instances: moderngl.Buffer | None = None
    instance_count: int = 0
    texture: moderngl.Texture | None = None
    vaos: dict | None = None  # program glo -> vertex array (dropped when the instance buffer changes)
    first_index: int = 0  # the whole draw is indices [first_index, first_index + index_count)
    lods: object = None  # heightmaps: clipgi.scene.heightmap.TerrainLods (chunks x LOD levels in the same buffers)
    inst_lo: np.ndarray | None = None  # (instances, 3) world boxes of the placed copies (frustum culling)
    inst_hi: np.ndarray | None = None
    items: list | None = None  # the (object_id, world_from_object) copies uploaded (re-uploaded on set_origin)
    chunks: object = None  # instance sets: a ChunkStream (records streamed per chunk, one indirect draw each)

    def vertex_array(self, ctx: moderngl.Context, program: moderngl.Program) -> moderngl.VertexArray:
        if self.vaos is None:
            self.vaos = {}
        vao = self.vaos.get(program.glo)
        if vao is None:
            vao = ctx.vertex_array(program, [(self.vbo, VERTEX_FORMAT, *VERTEX_ATTRIBUTES),
                                             (self.instances, INSTANCE_FORMAT, *INSTANCE_ATTRIBUTES)],
                                   index_buffer=self.ibo, index_element_size=4, skip_errors=True)
            self.vaos[program.glo] = vao
        return vao

    def drop_vertex_arrays(self):
        for vao in (self.vaos or {}).values():
            vao.release()
        self.vaos = None

    def release(self):
        self.drop_vertex_arrays()
        for b in (self.vbo, self.ibo, self.instances):
            if b is not None:
                b.release()
        self.instances = None


class ChunkStream:
    """The chunk side of an instance-set batch: which chunks' records are on the GPU, and each chunk's draw.

    ``lod_first`` / ``lod_count``: the index range of each level (0: the mesh, 1: the LOD mesh when the set has
    one), ``starts``: the set's CSR chunk starts (the base instance of a chunk's draw), ``lo`` / ``hi``: chunk
    boxes. ``ensure(chunks)`` writes the records of those not written yet (relative to ``origin``)."""

    def __init__(self, batch: Batch, iset, set_id: int, lod_first, lod_count):
        self.batch, self.iset, self.set_id = batch, iset, set_id
        self.lod_first = np.asarray(lod_first, np.int64)
        self.lod_count = np.asarray(lod_count, np.int64)
        self.starts = iset.starts
        self.counts = np.diff(iset.starts)
        self.lo, self.hi = iset.chunk_lo.astype(np.float64), iset.chunk_hi.astype(np.float64)
        self.nonempty = np.flatnonzero(self.counts > 0)
        self.written = np.zeros(iset.chunk_count, bool)
        self.origin = None
        self.records_written = 0  # copies uploaded so far (tests, the bench)

    def reset(self, origin) -> None:
        """The render origin changed: every chunk's records must be written again."""
        self.origin = origin
        self.written[:] = False

    def ensure(self, chunks) -> None:
        chunks = np.asarray(chunks, np.int64)
        todo = chunks[~self.written[chunks]]
        if not len(todo):
            return
        from ..scene.instance_set import ranges

        size = INSTANCE_DTYPE.itemsize
        for c in todo:  # one contiguous write per chunk (its copies are consecutive)
            a, b = int(self.starts[c]), int(self.starts[c + 1])
            rec = matrix_records(self.iset.transforms(ranges([a], [b])), self.set_id, self.origin)
            self.batch.instances.write(rec.tobytes(), offset=a * size)
            self.records_written += b - a
        self.written[todo] = True


class GpuScene:
    """The GPU resources of one Scene (see the module docstring)."""

    def __init__(self, ctx: moderngl.Context, scene):
        self.ctx = ctx
        self.scene_ref = weakref.ref(scene)
        self.revision = -1
        self.batches: dict[tuple, Batch] = {}
        self.instance_owner: dict[int, int] = {}  # instance id -> mesh id, as of the last sync
        self.textures: dict[int, tuple[Texture, moderngl.Texture]] = {}
        self.uploads = 0  # geometry uploads so far (tests check that unchanged scenes upload nothing)
        self.origin = np.zeros(3)  # the render origin the instance records are relative to (module docstring)

    def set_origin(self, origin) -> None:
        """Make the instance records relative to ``origin`` (3,) metres (None: the world origin)."""
        o = np.zeros(3) if origin is None else np.asarray(origin, np.float64).reshape(3)
        if np.array_equal(o, self.origin):
            return
        self.origin = o.copy()
        for b in self.batches.values():
            if b.items:
                self._set_instances(b, b.items)
            if b.chunks is not None:
                b.chunks.reset(self.origin if np.any(self.origin) else None)

    # -- uploads ----------------------------------------------------------------------------------
    def _texture(self, tex: Texture | None) -> moderngl.Texture | None:
        if tex is None:
            return None
        hit = self.textures.get(id(tex))
        if hit is not None and hit[0] is tex:
            return hit[1]
        rgba = tex.rgba[::-1]  # GL's first row is v = 0, the bottom of the image
        h, w = rgba.shape[:2]
        dtype = "f2" if h * w > HALF_FLOAT_TEXELS else "f4"
        data = np.ascontiguousarray(rgba.astype(np.float16 if dtype == "f2" else np.float32))
        g = self.ctx.texture((w, h), 4, data.tobytes(), dtype=dtype)
        g.repeat_x = g.repeat_y = True
        g.build_mipmaps()
        g.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        g.anisotropy = 8.0
        self.textures[id(tex)] = (tex, g)
        return g

    def _upload(self, key, source, vertices, faces, normals, uvs, material, extra_faces=None) -> Batch:
        n = len(vertices)
        data = np.zeros((n, 8), np.float32)
        data[:, 0:3] = vertices
        if normals is not None:
            data[:, 3:6] = normals
        if uvs is not None:
            data[:, 6:8] = uvs
        vbo = self.ctx.buffer(data.tobytes() if n else np.zeros(8, np.float32).tobytes())
        idx = np.ascontiguousarray(faces, np.int32).ravel()
        first = 0
        if extra_faces is not None:  # the LOD chunks first, the whole grid after them
            first = int(extra_faces.size)
            idx = np.concatenate([np.ascontiguousarray(extra_faces, np.int32).ravel(), idx])
        ibo = self.ctx.buffer(idx.tobytes() if idx.size else np.zeros(3, np.int32).tobytes())
        self.uploads += 1
        return Batch(key, source, material, vbo, ibo, int(idx.size) - first, normals is not None, uvs is not None,
                     first_index=first)

    def _upload_mesh(self, mid: int, mesh: Mesh) -> Batch:
        return self._upload(("mesh", mid), mesh, mesh.vertices, mesh.faces, mesh.normals, mesh.uvs, mesh.material)

    def _upload_heightmap(self, hid: int, hm: Heightmap) -> Batch:
        _, f, _ = hm.to_mesh_arrays()
        strides = LARGE_TERRAIN_STRIDES if max(hm.shape) > LARGE_TERRAIN_SAMPLES else TERRAIN_STRIDES
        lods = terrain_lods(hm, strides=strides, normals=heightmap_vertex_normals(hm))  # grid vertices first
        b = self._upload(("heightmap", hid), hm, lods.vertices, f, lods.normals, lods.uvs, hm.material(),
                         extra_faces=lods.indices)
        b.lods = lods
        return b

    def _upload_instance_set(self, sid: int, iset) -> Batch:
        """The set's mesh then its LOD mesh in one vertex / index buffer (LOD indices offset past the mesh's
        vertices), and an instance buffer with room for every copy, filled per chunk on demand (ChunkStream)."""
        mesh, lod = iset.mesh, iset.lod_mesh
        verts, faces, normals, uvs = [mesh.vertices], [mesh.faces], [mesh.normals], [mesh.uvs]
        counts = [mesh.triangle_count * 3]
        if lod is not None:
            verts.append(lod.vertices)
            faces.append(lod.faces + len(mesh.vertices))
            normals.append(lod.normals)
            uvs.append(lod.uvs)
            counts.append(lod.triangle_count * 3)
        has_n = all(n is not None for n in normals)
        has_uv = all(u is not None for u in uvs)
        b = self._upload(("iset", sid), iset, np.concatenate(verts), np.concatenate(faces),
                         np.concatenate(normals) if has_n else None, np.concatenate(uvs) if has_uv else None,
                         mesh.material)
        b.index_count = counts[0]
        b.instance_count = len(iset)
        b.instances = self.ctx.buffer(reserve=max(len(iset), 1) * INSTANCE_DTYPE.itemsize)
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        b.chunks = ChunkStream(b, iset, sid, first, counts)
        b.chunks.reset(self.origin if np.any(self.origin) else None)
        return b

    def _set_instances(self, batch: Batch, items):
        batch.drop_vertex_arrays()
        if batch.instances is not None:
            batch.instances.release()
            batch.instances = None
        batch.instance_count = len(items)
        batch.inst_lo = batch.inst_hi = None
        batch.items = list(items)
        if items:
            origin = self.origin if np.any(self.origin) else None
            batch.instances = self.ctx.buffer(instance_records(items, origin).tobytes())
            src = batch.source
            if isinstance(src, Mesh) and len(src.vertices):
                lo, hi = src.object_bounds()
                corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                                    for z in (lo[2], hi[2])])
                m = np.stack([np.asarray(t, np.float64) for _, t in items])
                w = np.einsum("nij,cj->nci", m, corners)[..., :3]
                batch.inst_lo, batch.inst_hi = w.min(axis=1), w.max(axis=1)

    # -- sync -------------------------------------------------------------------------------------
    def sync(self, scene) -> None:
        """Bring the GPU copy up to ``scene.revision``, touching only what changed."""
        if scene.revision == self.revision:
            return
        if self.revision < 0 or scene.revision < self.revision:
            dirty_meshes, dirty_hms = set(scene.meshes) | {k[1] for k in self.batches if k[0] == "mesh"}, \
                set(scene.heightmaps) | {k[1] for k in self.batches if k[0] == "heightmap"}
            dirty_sets = set(scene.instance_sets) | {k[1] for k in self.batches if k[0] == "iset"}
        else:
            dirty_meshes, dirty_hms, dirty_sets = set(), set(), set()
            for c in scene.changes_since(self.revision):
                oid = c.object_id
                if c.kind != "geometry" or oid is None:
                    continue
                if oid in scene.instances:
                    dirty_meshes.add(scene.instances[oid].mesh_id)
                if oid in self.instance_owner:
                    dirty_meshes.add(self.instance_owner[oid])
                if oid in scene.meshes or ("mesh", oid) in self.batches:
                    dirty_meshes.add(oid)
                if oid in scene.heightmaps or ("heightmap", oid) in self.batches:
                    dirty_hms.add(oid)
                if oid in scene.instance_sets or ("iset", oid) in self.batches:
                    dirty_sets.add(oid)
        copies: dict[int, list] = {}
        for item in scene.draw_items():
            if item.mesh_id in dirty_meshes:
                copies.setdefault(item.mesh_id, []).append((item.object_id, item.world_from_object))
        for mid in dirty_meshes:
            mesh = scene.meshes.get(mid)
            batch, _ = self._sync_batch(("mesh", mid), mesh, lambda m=mid, x=mesh: self._upload_mesh(m, x))
            if batch is not None:
                batch.material = mesh.material
                self._set_instances(batch, copies.get(mid, []))
        for hid in dirty_hms:
            hm = scene.heightmaps.get(hid)
            batch, new = self._sync_batch(("heightmap", hid), hm, lambda h=hid, x=hm: self._upload_heightmap(h, x))
            if new:
                self._set_instances(batch, [(hid, np.eye(4))])
        for sid in dirty_sets:
            iset = scene.instance_sets.get(sid)
            self._sync_batch(("iset", sid), iset, lambda i=sid, x=iset: self._upload_instance_set(i, x))
        self.instance_owner = {iid: inst.mesh_id for iid, inst in scene.instances.items()}
        self.revision = scene.revision

    def _sync_batch(self, key, source, upload):
        """Drop the batch of ``key`` when its source object is gone or replaced; upload it when missing.
        Returns (batch or None, whether it was uploaded now)."""
        old = self.batches.get(key)
        if old is not None and (source is None or old.source is not source):
            old.release()
            del self.batches[key]
            old = None
        if source is None:
            return None, False
        if old is None:
            self.batches[key] = upload()
            return self.batches[key], True
        return old, False

    def refresh_materials(self) -> None:
        """Material objects may be replaced on a mesh in place: pick up the current ones and their textures."""
        scene = self.scene_ref()
        used = set()
        for key, b in self.batches.items():
            if key[0] == "mesh" and scene is not None and key[1] in scene.meshes:
                b.material = scene.meshes[key[1]].material
            if key[0] == "iset" and scene is not None and key[1] in scene.instance_sets:
                b.material = scene.instance_sets[key[1]].mesh.material
            tex = b.material.base_color_texture
            b.texture = self._texture(tex)
            if tex is not None:
                used.add(id(tex))
        for tid in [t for t in self.textures if t not in used]:
            self.textures.pop(tid)[1].release()

    def release(self) -> None:
        for b in self.batches.values():
            b.release()
        for _, g in self.textures.values():
            g.release()
        self.batches.clear()
        self.textures.clear()
        self.revision = -1
