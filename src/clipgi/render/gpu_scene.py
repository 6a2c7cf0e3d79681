"""GPU copies of a scene's geometry and textures, kept in sync incrementally.

Per mesh: one interleaved vertex buffer (position, normal, uv), one index buffer, and one per-instance
buffer holding every placed copy (the mesh itself plus its instances): world_from_object (column-major
mat4), the normal matrix (inverse transpose of its 3x3, column-major mat3), det(3x3) (mirrored
transforms flip the winding) and the object id. All copies of a mesh are drawn with one instanced call.

Syncing reads ``scene.changes_since(revision)``: geometry is uploaded only for meshes / heightmaps that
were added (or replaced); a moved or added / removed instance re-uploads only that mesh's small instance
buffer. Transforms edited in place must be reported with ``scene.mark_moved(id)``; materials are plain
uniforms read every frame, so editing them needs nothing.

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
HALF_FLOAT_TEXELS = 1 << 20  # textures above this many texels are stored as 16-bit floats on the GPU


def instance_records(items: list[tuple[int, np.ndarray]], origin=None) -> np.ndarray:
    """Per-instance records for (object_id, world_from_object 4x4) pairs (vectorised over instances); origin:
    (3,) metres subtracted from the translations in float64 (the render origin), None: world."""
    rec = np.zeros(len(items), INSTANCE_DTYPE)
    if not items:
        return rec
    m = np.stack([np.asarray(t, np.float64) for _, t in items])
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
    rec["id"] = [oid for oid, _ in items]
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
        lods = terrain_lods(hm, normals=heightmap_vertex_normals(hm))  # the grid's own vertices come first
        b = self._upload(("heightmap", hid), hm, lods.vertices, f, lods.normals, lods.uvs, hm.material(),
                         extra_faces=lods.indices)
        b.lods = lods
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
        else:
            dirty_meshes, dirty_hms = set(), set()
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
