"""The renderer without OpenGL: the g-buffer ray-cast on the CPU with Embree, direct light by shadow rays.

Where no OpenGL context can be made (or ``CLIPGI_NO_GL=1``, or ``Renderer(backend="embree")``,
``GIConfig.render_backend = "embree"``), ``clipgi.Renderer()`` is an :class:`EmbreeRenderer` (clipgi.render.context
says so once, with the fix). It gives what the GL g-buffer pass (clipgi.render.rasterizer) gives, per pixel centre:

- one primary ray per pixel from the near plane to the far plane (Camera.pixel_directions; the view depth
  range the rasterizer's clip planes keep), closest hit through Embree (clipgi.trace.embree.closest_hits);
- position = the hit triangle's corners interpolated with Embree's barycentrics (1 - u - v, u, v), depth =
  dot(p - camera.position, camera.forward);
- shading normal = the vertex normals interpolated with the same barycentrics, normalised, negated on a back
  face; meshes without normals (or a degenerate interpolated normal) take the face normal turned toward the
  viewer -- the rasterizer's rule;
- albedo = base_color x texture.rgb x (1 - metalness), the texture read at the interpolated uv, trilinear over a
  box-filtered mip pyramid at the level of the pixel's footprint (see MAX_ANISOTROPY); alpha cutout
  (texture.a x opacity < alpha_cutoff) and single-sided back faces let the ray go on (up to MAX_LAYERS surfaces
  a pixel), as the rasterizer's ``discard`` does;
- emission, roughness, metalness, object id from the material and the placed mesh;
- the albedo weathered by the scene's surface rule (clipgi.scene.surface) with the normal toward the viewer.

Direct light is the lighting pass's formula (clipgi.render.lighting): the sun times max(0, n.l) times its
visibility, which is one Embree shadow ray from the hit (moved SHADOW_OFFSET_M plus float32 rounding off the
surface, on the viewer's side) instead of a filtered shadow-map lookup -- so shadows are hard (0 or 1) where
GL's PCF softens a few texels; point and spot lights unshadowed, as there, each pixel summing only the lights
whose range reaches it (clipgi.trace.light_grid). Composition and tone mapping are the
NumPy ones the GL path's ``render`` uses (clipgi.render.shading, clipgi.render.tonemap).

The world-space triangles are rebuilt when the scene's revision changes (a placed copy whose mesh and transform
did not change keeps its arrays); materials are read every frame, as the GL path's uniforms are.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from ..gbuffer import GBuffer
from ..scene.camera import Camera
from ..scene.scene import Scene
from ..scene.surface import weathered_albedo
from ..trace.light_grid import cached_light_grid, punctual_arrays, punctual_irradiance
from .lighting import MIN_DISTANCE
from .renderer import NEAR_FAR_MARGIN, Renderer
from .scene_cache import synced_resources

MAX_LAYERS = 8  # surfaces a primary or shadow ray may pass (cut-out texels, culled back faces) before it stops
# the mip level's footprint: max(major / MAX_ANISOTROPY, minor) texels (EXT_texture_filter_anisotropic). The GL
# sampler asks for anisotropy 8, but llvmpipe's picture (Mesa 22.3) matched the isotropic level (major axis)
# best: a far, grazing textured floor differed in 70 % of its pixels at 1 against 90 % at 8 (hard checker edges)
MAX_ANISOTROPY = 1.0
SHADOW_OFFSET_M = 1e-4  # shadow rays start this far off the surface (plus SHADOW_OFFSET_ULPS of float32 rounding)
SHADOW_OFFSET_ULPS = 8.0
SKIP_ULPS = 16.0  # a ray passing a surface starts again this many float32 ulps of its coordinates beyond it
DEGENERATE_NORMAL2 = 1e-20  # |interpolated normal|^2 below this: the face normal (the rasterizer's threshold)
_F32_EPS = float(np.finfo(np.float32).eps)


class _Placed:
    """World-space arrays of one placed mesh (or heightmap): triangles, vertex normals, uvs (T, 3, k) float32."""

    __slots__ = ("key", "normals", "tris", "uvs")

    def __init__(self, key, tris, normals, uvs):
        self.key, self.tris, self.normals, self.uvs = key, tris, normals, uvs


def _place(vertices, faces, normals, uvs, m) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(T, 3, 3) world triangles, normals (inverse transpose) and (T, 3, 2) uvs of a mesh at world_from_object m.
    A mirroring transform swaps corners 1 and 2 so that counter-clockwise seen from outside stays the front."""
    m = np.asarray(m, np.float64)
    a = m[:3, :3]
    f = np.asarray(faces, np.int64)
    if np.linalg.det(a) < 0:
        f = f[:, [0, 2, 1]]
    v = np.asarray(vertices, np.float64) @ a.T + m[:3, 3]
    tris = v[f].astype(np.float32)
    nw = None
    if normals is not None:
        det = np.linalg.det(a)
        nm = np.linalg.inv(a).T if abs(det) > 1e-30 else np.eye(3)
        nw = (np.asarray(normals, np.float64) @ nm.T)[f].astype(np.float32)
    uvw = None if uvs is None else np.asarray(uvs, np.float32)[f]
    return tris, nw, uvw


class _CpuScene:
    """The triangles of one Scene for ray casting: concatenated per-triangle arrays, the batch (mesh or heightmap)
    and object id of each triangle, and an Embree scene of them (clipgi.trace.embree.TriangleOccluder)."""

    def __init__(self, scene: Scene):
        self.scene_ref = weakref.ref(scene)
        self.revision = -1
        self.placed: dict = {}  # (object id, kind) -> (_Placed, the source object, transform bytes)
        self.occluder = None
        self.batch_keys: list = []
        self.builds = 0

    def sync(self, scene: Scene) -> None:
        if scene.revision == self.revision:
            return
        from ..trace.embree import TriangleOccluder
        from .gpu_scene import heightmap_vertex_normals

        keep, parts = {}, []
        for item in scene.draw_items():
            mesh = item.mesh
            if not len(mesh.faces):
                continue
            tkey = np.asarray(item.world_from_object, np.float64).tobytes()
            old = self.placed.get((item.object_id, "mesh"))
            if old is not None and old[1] is mesh and old[2] == tkey:
                p = old[0]
            else:
                p = _Placed(("mesh", item.mesh_id), *_place(mesh.vertices, mesh.faces, mesh.normals, mesh.uvs,
                                                            item.world_from_object))
            keep[(item.object_id, "mesh")] = (p, mesh, tkey)
            parts.append((item.object_id, p))
        for hid, hm in scene.heightmaps.items():
            old = self.placed.get((hid, "heightmap"))
            if old is not None and old[1] is hm:
                p = old[0]
            else:
                v, f, uv = hm.to_mesh_arrays()
                p = _Placed(("heightmap", hid), *_place(v, f, heightmap_vertex_normals(hm), uv, np.eye(4)))
            keep[(hid, "heightmap")] = (p, hm, b"")
            parts.append((hid, p))
        self.placed = keep
        keys = sorted({p.key for _, p in parts})
        index = {k: i for i, k in enumerate(keys)}
        self.batch_keys = keys
        n = [len(p.tris) for _, p in parts]
        total = int(sum(n))
        self.tris = np.zeros((total, 3, 3), np.float32)
        self.normals = np.zeros((total, 3, 3), np.float32)
        self.uvs = np.zeros((total, 3, 2), np.float32)
        self.batch = np.zeros(total, np.int32)
        self.object_id = np.zeros(total, np.int32)
        self.has_normals = np.zeros(len(keys), bool)
        at = 0
        for (oid, p), k in zip(parts, n):
            s = slice(at, at + k)
            self.tris[s] = p.tris
            if p.normals is not None:
                self.normals[s] = p.normals
                self.has_normals[index[p.key]] = True
            if p.uvs is not None:
                self.uvs[s] = p.uvs
            self.batch[s] = index[p.key]
            self.object_id[s] = oid
            at += k
        e1, e2 = self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0]
        self.face_normal = np.cross(e1, e2)  # right-handed: toward the side the corners are counter-clockwise from
        self.area = 0.5 * np.linalg.norm(self.face_normal, axis=1)
        du1, du2 = self.uvs[:, 1] - self.uvs[:, 0], self.uvs[:, 2] - self.uvs[:, 0]
        self.uv_area = 0.5 * np.abs(du1[:, 0] * du2[:, 1] - du1[:, 1] * du2[:, 0])
        if self.occluder is not None:
            self.occluder.close()
        self.occluder = TriangleOccluder(self.tris)
        self.revision = scene.revision
        self.builds += 1

    def materials(self, scene: Scene) -> list:
        """The current material of each batch (materials may be replaced in place; read every frame)."""
        out = []
        for kind, oid in self.batch_keys:
            out.append(scene.meshes[oid].material if kind == "mesh" else scene.heightmaps[oid].material())
        return out

    def release(self) -> None:
        if self.occluder is not None:
            self.occluder.close()
            self.occluder = None


class _MipTexture:
    """A Texture's box-filtered mip pyramid in GL orientation (row 0 = v = 0, the image's bottom), RGBA float32."""

    def __init__(self, tex):
        level = np.ascontiguousarray(tex.rgba[::-1], np.float32)
        self.levels = [level]
        while max(level.shape[:2]) > 1:
            h, w = level.shape[:2]
            h2, w2 = max(h // 2, 1), max(w // 2, 1)
            a = level[:h2 * 2 if h > 1 else 1, :w2 * 2 if w > 1 else 1]
            a = a.reshape(h2, a.shape[0] // h2, w2, a.shape[1] // w2, 4).mean(axis=(1, 3))
            level = np.ascontiguousarray(a, np.float32)
            self.levels.append(level)
        self.size = self.levels[0].shape[1], self.levels[0].shape[0]

    @staticmethod
    def _bilinear(img, u, v):
        h, w = img.shape[:2]
        x = u * w - 0.5
        y = v * h - 0.5
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        x0 = x0.astype(np.int64) % w
        y0 = y0.astype(np.int64) % h
        x1, y1 = (x0 + 1) % w, (y0 + 1) % h
        return ((img[y0, x0] * (1 - fx) + img[y0, x1] * fx) * (1 - fy)
                + (img[y1, x0] * (1 - fx) + img[y1, x1] * fx) * fy)

    def sample(self, uv: np.ndarray, lod: np.ndarray) -> np.ndarray:
        """(N, 4) RGBA at uv (N, 2) (repeat addressing), trilinear between the mip levels around lod (N,)."""
        u, v = uv[:, 0].astype(np.float64), uv[:, 1].astype(np.float64)
        lod = np.clip(np.nan_to_num(lod, nan=0.0), 0.0, len(self.levels) - 1)
        lo = np.floor(lod).astype(np.int64)
        f = (lod - lo)[:, None]
        out = np.zeros((len(u), 4), np.float64)
        for k in np.unique(lo):
            s = lo == k
            a = self._bilinear(self.levels[k], u[s], v[s])
            if k + 1 < len(self.levels):
                b = self._bilinear(self.levels[k + 1], u[s], v[s])
                a = a * (1 - f[s]) + b * f[s]
            out[s] = a
        return out.astype(np.float32)


class CpuGBuffer(GBuffer):
    """A g-buffer the EmbreeRenderer made, returned where the GL renderer returns one left on the GPU
    (``render_gbuffer_gpu``): it is all in memory, so ``gathered`` (the async hand-over) is the g-buffer itself."""

    def gathered(self, count: int, rng) -> CpuGBuffer:  # the GpuGBuffer interface
        return self


class EmbreeRenderer(Renderer):
    """The CPU renderer (see the module docstring): ``render_gbuffer``, ``render`` (and ``render_gbuffer_gpu`` /
    ``render_frame`` without GPU irradiance textures) as :class:`clipgi.Renderer` has them. It takes Renderer's
    arguments; the shadow-map, culling, LOD and pixel-mask ones mean nothing here (no shadow maps; every triangle is
    traced, the heightmaps at full resolution). ``ctx`` is None."""

    backend = "embree"

    def __init__(self, context=None, shadow_map_size: int = 2048, shadow_cascades: int = 3,
                 shadow_cache: bool = False, cull: bool = True, terrain_lod: bool = True,
                 backend: str = "embree", pixel_masks: bool = True):
        if context is not None:
            raise ValueError("EmbreeRenderer draws without OpenGL: pass no context")
        self.ctx = None
        self._own_context = False
        self.shadow_map_size, self.shadow_cascades = int(shadow_map_size), int(shadow_cascades)
        self.cull, self.terrain_lod = bool(cull), bool(terrain_lod)
        self.pixel_masks = bool(pixel_masks)
        self.horizon_fill = True  # as Renderer's
        self._scenes: dict[int, _CpuScene] = {}
        self._textures: dict[int, tuple] = {}  # id(Texture) -> (weakref, _MipTexture)
        self._gbuffer_generation = 0
        self.last_drawset = None
        self.last_gbuffer: GBuffer | None = None

    # -- scene ----------------------------------------------------------------------------------------
    def cpu_scene(self, scene: Scene) -> _CpuScene:
        """The synced ray-casting copy of ``scene`` (for tests and tools)."""
        return synced_resources(self._scenes, scene, _CpuScene)

    def gpu_scene(self, scene: Scene):
        raise RuntimeError("EmbreeRenderer has no GPU scene (no OpenGL): use cpu_scene")

    def _mip(self, tex) -> _MipTexture:
        hit = self._textures.get(id(tex))
        if hit is not None and hit[0]() is tex:
            return hit[1]
        for k in [k for k, (ref, _) in self._textures.items() if ref() is None]:
            del self._textures[k]
        m = _MipTexture(tex)
        self._textures[id(tex)] = (weakref.ref(tex), m)
        return m

    # -- materials, per hit ------------------------------------------------------------------------------
    def _material_table(self, mats):
        """Per-batch arrays of the materials' uniforms."""
        return {
            "base": np.array([m.base_color for m in mats], np.float32).reshape(-1, 3),
            "emission": np.array([m.emission for m in mats], np.float32).reshape(-1, 3),
            "roughness": np.array([m.roughness for m in mats], np.float32),
            "metalness": np.array([m.metalness for m in mats], np.float32),
            "opacity": np.array([m.opacity for m in mats], np.float32),
            "cutoff": np.array([-1.0 if m.alpha_cutoff is None else m.alpha_cutoff for m in mats], np.float32),
            "double_sided": np.array([bool(m.double_sided) for m in mats], bool),
            "foliage": np.array([bool(m.foliage) for m in mats], bool),
            "textures": [None if m.base_color_texture is None else self._mip(m.base_color_texture) for m in mats],
        }

    def _texels(self, g: _CpuScene, table, prim, u, v, t, d, footprint) -> np.ndarray:
        """(N, 4) texture RGBA at the hits (1 where the material has no texture). footprint: (N,) metres a pixel
        spans across the ray at the hit (the GL sampler's minor axis)."""
        out = np.ones((len(prim), 4), np.float32)
        b = g.batch[prim]
        for k, mip in enumerate(table["textures"]):
            if mip is None:
                continue
            s = np.flatnonzero(b == k)
            if not len(s):
                continue
            p = prim[s]
            w = np.stack([1 - u[s] - v[s], u[s], v[s]], axis=1)[:, :, None]
            uv = (g.uvs[p] * w).sum(axis=1)
            # texels per metre on the surface (isotropic), the footprint's minor / major axes (a tilted surface
            # stretches the footprint by 1 / cos): the GL anisotropic LOD log2(max(major / N, minor) texels)
            tw, th = mip.size
            density = np.sqrt(g.uv_area[p] * tw * th / np.maximum(g.area[p], 1e-30))
            n = g.face_normal[p]
            cos = np.abs((n * d[s]).sum(axis=1)) / np.maximum(np.linalg.norm(n, axis=1), 1e-30)
            minor = footprint[s]
            major = minor / np.maximum(cos, 1e-6)
            size = np.maximum(major / MAX_ANISOTROPY, minor) * density
            out[s] = mip.sample(uv, np.log2(np.maximum(size, 1e-30)))
        return out

    # -- rays ---------------------------------------------------------------------------------------------
    def _first_surfaces(self, g: _CpuScene, table, origins, dirs, t_max, footprint_per_m, primary: bool):
        """Closest hits that a surface keeps (not cut out; for primary rays, not a culled back face), passing up
        to MAX_LAYERS others. Returns (t (N,) float64 from the origins, inf = none; prim, u, v; texels (N, 4);
        front (N,) bool)."""
        n = len(origins)
        t_out = np.full(n, np.inf)
        prim_out = np.full(n, -1, np.int64)
        u_out, v_out = np.zeros(n, np.float32), np.zeros(n, np.float32)
        tex_out = np.ones((n, 4), np.float32)
        front_out = np.zeros(n, bool)
        live = np.arange(n)
        o = np.asarray(origins, np.float64).copy()
        start = np.zeros(n)  # distance already travelled past skipped surfaces
        cut_any = bool(np.any(table["cutoff"] >= 0))
        cull_any = primary and not bool(np.all(table["double_sided"]))
        for _ in range(MAX_LAYERS):
            if not len(live):
                break
            tm = t_max[live] - start[live]
            t, prim, u, v = g.occluder.closest_hits(o[live], dirs[live], np.maximum(tm, 0.0))
            hit = (prim >= 0) & (tm > 0)
            live, t, prim, u, v = live[hit], t[hit].astype(np.float64), prim[hit].astype(np.int64), u[hit], v[hit]
            d = dirs[live]
            front = (g.face_normal[prim] * d).sum(axis=1) < 0
            b = g.batch[prim]
            tt = start[live] + t
            texel = np.ones((len(live), 4), np.float32)
            if primary or cut_any:
                texel = self._texels(g, table, prim, u, v, tt, d, tt * footprint_per_m[live])
            reject = np.zeros(len(live), bool)
            if cut_any:
                reject |= (table["cutoff"][b] >= 0) & (texel[:, 3] * table["opacity"][b] < table["cutoff"][b])
            if cull_any:
                reject |= ~table["double_sided"][b] & ~front
            keep = ~reject
            k = live[keep]
            t_out[k], prim_out[k], u_out[k], v_out[k] = tt[keep], prim[keep], u[keep], v[keep]
            tex_out[k], front_out[k] = texel[keep], front[keep]
            live, t = live[reject], t[reject]
            if not len(live):
                break
            step = t + SKIP_ULPS * _F32_EPS * (np.abs(o[live]).max(axis=1) + t) + 1e-7
            o[live] += dirs[live] * step[:, None]
            start[live] += step
        return t_out, prim_out, u_out, v_out, tex_out, front_out

    # -- the g-buffer ----------------------------------------------------------------------------------
    def render_gbuffer(self, scene: Scene, camera: Camera) -> CpuGBuffer:
        """Ray-cast ``scene`` seen by ``camera`` into a :class:`clipgi.GBuffer`, lighting fields included."""
        self._check(scene, camera)
        self._gbuffer_generation += 1
        g = self.cpu_scene(scene)
        h, w = camera.height, camera.width
        dirs = camera.pixel_directions().reshape(-1, 3).astype(np.float64)
        fwd = camera.forward
        cos = dirs @ fwd  # > 0 inside the frustum
        far = self._depth_range_camera(camera, scene.bounds).far if len(g.tris) else camera.far
        t0 = camera.near / cos
        t_max = far / cos - t0
        origins = camera.position + dirs * t0[:, None]
        pixel = 2.0 * math.tan(math.radians(camera.fov_deg) / 2) / h  # view-plane metres per pixel at depth 1
        table = self._material_table(g.materials(scene))
        _, prim, u, v, texel, front = self._first_surfaces(g, table, origins, dirs, t_max, pixel * cos, True)
        hit = prim >= 0
        n_px = h * w
        pos = np.zeros((n_px, 3), np.float32)
        nrm = np.zeros((n_px, 3), np.float32)
        alb = np.zeros((n_px, 3), np.float32)
        emi = np.zeros((n_px, 3), np.float32)
        rough = np.zeros(n_px, np.float32)
        metal = np.zeros(n_px, np.float32)
        oid = np.full(n_px, -1, np.int32)
        depth = np.full(n_px, np.inf, np.float32)
        face = np.zeros((n_px, 3), np.float32)
        if np.any(hit):
            p, uu, vv = prim[hit], u[hit], v[hit]
            bw = np.stack([1 - uu - vv, uu, vv], axis=1)[:, :, None]
            x = (g.tris[p] * bw).sum(axis=1)
            b = g.batch[p]
            fn = g.face_normal[p].astype(np.float64)
            fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-30)
            to_eye = camera.position - x
            fn = np.where(((fn * to_eye).sum(axis=1) < 0)[:, None], -fn, fn)  # the face normal toward the viewer
            sn = (g.normals[p] * bw).sum(axis=1).astype(np.float64)
            n2 = (sn * sn).sum(axis=1)
            smooth = g.has_normals[b] & (n2 > DEGENERATE_NORMAL2)
            sn = sn / np.sqrt(np.maximum(n2, 1e-300))[:, None]
            sn = np.where(front[hit][:, None], sn, -sn)
            n_hit = np.where(smooth[:, None], sn, fn)
            m = table["metalness"][b]
            pos[hit], nrm[hit], face[hit] = x, n_hit, fn
            alb[hit] = table["base"][b] * texel[hit][:, :3] * (1.0 - m)[:, None]
            if scene.surface_params is not None:  # wetness, snow, autumn (clipgi.scene.surface), as the GL shader
                alb[hit] = weathered_albedo(alb[hit], n_hit[:, 1], table["foliage"][b], scene.surface_params)
            emi[hit] = table["emission"][b]
            rough[hit], metal[hit] = table["roughness"][b], m
            oid[hit] = g.object_id[p]
            depth[hit] = (x - camera.position) @ fwd
        direct, vis = self._direct_light(g, table, scene, pos, nrm, face, hit)
        gb = CpuGBuffer(position=pos.reshape(h, w, 3), normal=nrm.reshape(h, w, 3), albedo=alb.reshape(h, w, 3),
                        emission=emi.reshape(h, w, 3), roughness=rough.reshape(h, w), metalness=metal.reshape(h, w),
                        object_id=oid.reshape(h, w), depth=depth.reshape(h, w),
                        direct_irradiance=direct.reshape(h, w, 3), sun_visibility=vis.reshape(h, w), camera=camera)
        self.last_gbuffer = gb
        return gb

    def _direct_light(self, g, table, scene, pos, nrm, face, hit):
        """(direct (N, 3), sun visibility (N,)) float32: clipgi.render.lighting's formula, the sun's visibility by one
        shadow ray a pixel."""
        n_px = len(pos)
        e = np.zeros((n_px, 3), np.float64)
        vis = np.zeros(n_px, np.float32)
        idx = np.flatnonzero(hit)
        if not len(idx):
            return e.astype(np.float32), vis
        p = pos[idx].astype(np.float64)
        n = nrm[idx].astype(np.float64)
        sun = scene.sun
        if sun is not None and len(g.tris):
            l = np.asarray(sun.direction, np.float64)
            ndl = n @ l
            lit = ndl > 0
            if np.any(lit):
                pl = p[lit]
                off = SHADOW_OFFSET_M + SHADOW_OFFSET_ULPS * _F32_EPS * np.abs(pl).max(axis=1)
                o = pl + face[idx][lit] * off[:, None]
                d = np.broadcast_to(l, o.shape)
                lo, hi = scene.bounds
                reach = float(np.linalg.norm(hi - lo)) * NEAR_FAR_MARGIN + float(np.abs(o).max()) * 1e-6 + 1.0
                if bool(np.any(table["cutoff"] >= 0)):  # cut-out texels let light through: pass them
                    t = self._first_surfaces(g, table, o, np.ascontiguousarray(d), np.full(len(o), reach),
                                             np.zeros(len(o)), False)[0]
                    blocked = np.isfinite(t)
                else:
                    blocked = g.occluder.occluded(o, d, np.full(len(o), reach, np.float32))
                v_lit = np.where(blocked, 0.0, 1.0)
                vis[idx[lit]] = v_lit
                e[idx[lit]] += np.asarray(sun.irradiance, np.float64) * (ndl[lit] * v_lit)[:, None]
        # point and spot lights through the light grid (clipgi.trace.light_grid): each pixel sums the lights in reach
        pl = punctual_arrays(scene.point_lights.values(), scene.spot_lights.values())
        if len(pl):
            e[idx] += punctual_irradiance(p, n, pl, cached_light_grid(pl.position, pl.range), MIN_DISTANCE)
        return e.astype(np.float32), vis

    def render_gbuffer_gpu(self, scene: Scene, camera: Camera) -> CpuGBuffer:
        """What the GL renderer leaves on the GPU: here the whole g-buffer, in memory (GIConfig.frame_pipeline "gpu"
        without OpenGL)."""
        return self.render_gbuffer(scene, camera)

    def current_gbuffer_gpu(self, camera: Camera, stride: int = 1):
        raise RuntimeError("current_gbuffer_gpu needs the OpenGL renderer (the viewer's shown frame)")

    def render_frame(self, scene: Scene, camera: Camera, gi=None, extra=None, half_res: bool = False) -> np.ndarray:
        """``render`` with the ambient fallback (plus ``extra``); the GPU irradiance textures (``gi``) need OpenGL:
        GI.render composes with NumPy on this renderer."""
        if gi is not None:
            raise RuntimeError("render_frame with GPU irradiance textures needs OpenGL; GI.render uses the NumPy "
                               "pipeline on the EmbreeRenderer")
        if extra is None:
            return self.render(scene, camera)
        from .shading import ambient_irradiance

        amb = ambient_irradiance(scene.sky)
        return self.render(scene, camera, indirect=lambda p, n: amb + np.asarray(extra(p, n), np.float32))

    # -- lifetime -------------------------------------------------------------------------------------
    def release(self) -> None:
        for g in self._scenes.values():
            g.release()
        self._scenes.clear()
        self._textures.clear()

    def __repr__(self) -> str:
        return f"EmbreeRenderer({len(self._scenes)} scene(s))"
