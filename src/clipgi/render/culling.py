"""What each draw call draws: frustum culling per placed copy and distance LODs for heightmap terrain.

A :class:`DrawSet` is made once a frame from the camera (``Renderer(cull=..., terrain_lod=...)``): the LOD level
of each terrain chunk (clipgi.scene.heightmap.terrain_lods) follows the chunk box's distance d from the camera,
    level = the largest l with strides[l] * cell_size * LOD_DISTANCE <= d
and is the same in every pass of the frame (the shadow cascades draw what the view draws). Each pass then asks
for its matrix's frustum planes (Gribb & Hartmann: rows of clip_from_world) and draws only the instances and
chunks whose world box is not wholly outside one plane, as one glMultiDrawElementsIndirect per batch (GL 4.3+;
older contexts fall back to the uncut draw).

Instance sets (clipgi.scene.instance_set, clipgi.render.gpu_scene.ChunkStream) are drawn **per chunk**: a chunk
whose box lies within ``lod_distance`` of the camera draws its copies with the full mesh (level 0), within
``draw_distance`` with the set's LOD mesh (level 1; the full mesh when the set has none), and beyond that not at
all (level -1). Both distances follow the object's size r (its largest reach from its axis, metres, unscaled):
    lod_distance = INSTANCE_LOD_PER_METRE * r,  draw_distance = min(INSTANCE_DRAW_PER_METRE * r, INSTANCE_DRAW_MAX)
so a 2.7 m canopy goes to its LOD at 54 m and away at 324 m, a 6.6 m house stays full to 132 m and is drawn to
792 m, a 0.4 m trunk (under its canopy) is gone at 45 m. (On llvmpipe, 2 shared cores, the Puget Sound drive's
g-buffer + 3 shadow cascades took 1.4 s a frame at 40 / 300 / 1500 m -- 1.0 M triangles -- and 0.9 s at these,
0.41 M.) Each drawn chunk is one indirect command (its copies
are one contiguous range of the instance buffer); a chunk's records are streamed to the GPU the first frame it
is drawn.
"""

from __future__ import annotations

import numpy as np

LOD_DISTANCE = 16.0  # metres of distance per metre of triangle edge before the next coarser stride
INSTANCE_LOD_PER_METRE = 20.0  # instance sets: metres of distance per metre of object size, full mesh to LOD
INSTANCE_DRAW_PER_METRE = 120.0  # ... and to not drawn at all
INSTANCE_DRAW_MAX = 800.0  # metres: no instance-set chunk is drawn farther


def frustum_planes(clip_from_world: np.ndarray) -> np.ndarray:
    """(6, 4) planes (a, b, c, d), inside where a x + b y + c z + d >= 0 (not normalized)."""
    m = np.asarray(clip_from_world, np.float64)
    return np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])


def boxes_visible(planes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) bool: box [lo, hi] not wholly outside any plane (conservative)."""
    n = planes[:, :3]
    p = np.where(n[None, :, :] > 0, hi[:, None, :], lo[:, None, :])  # the corner farthest along each normal
    return np.all(np.einsum("kpj,pj->kp", p, n) + planes[None, :, 3] >= 0, axis=1)


def box_distance(point, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    q = np.clip(np.asarray(point, np.float64)[None, :], lo, hi)
    return np.linalg.norm(q - np.asarray(point, np.float64)[None, :], axis=1)


def lod_levels(lods, cell_size: float, camera_position) -> np.ndarray:
    d = box_distance(camera_position, lods.lo, lods.hi)
    edge = np.asarray(lods.strides, np.float64) * cell_size * LOD_DISTANCE
    return np.maximum(np.searchsorted(edge, d, side="right") - 1, 0).astype(np.int64)


def instance_levels(chunks, camera_position) -> np.ndarray:
    """Per chunk of an instance set's ChunkStream: 0 full mesh, 1 LOD mesh, -1 not drawn (module docstring)."""
    lv = np.full(len(chunks.counts), -1, np.int64)
    rows = chunks.nonempty
    if not len(rows):
        return lv
    r = chunks.iset.object_radius
    d = box_distance(camera_position, chunks.lo[rows], chunks.hi[rows])
    far = 1 if len(chunks.lod_count) > 1 else 0
    lv[rows] = np.where(d <= INSTANCE_LOD_PER_METRE * r, 0,
                        np.where(d <= min(INSTANCE_DRAW_PER_METRE * r, INSTANCE_DRAW_MAX), far, -1))
    return lv


class DrawSet:
    """One frame's draw choices: ``cull`` (frustum-cull instances and chunks per pass), ``levels`` (batch key ->
    per-chunk LOD level; None: level 0, the full grid). ``triangles`` / ``draws`` count what was drawn."""

    def __init__(self, cull: bool = True, levels: dict | None = None, buffers: dict | None = None):
        self.cull = bool(cull)
        self._buffers = {} if buffers is None else buffers  # ctx id -> the indirect buffer (the renderer's)
        self.levels = levels or {}
        self.triangles = 0
        self.draws = 0

    def commands(self, batch, clip_from_world) -> np.ndarray | None:
        """(K, 5) uint32 indirect commands (count, instances, first index, base vertex, base instance) for
        ``batch`` seen through ``clip_from_world``; None: draw it whole as usual."""
        planes = frustum_planes(clip_from_world) if self.cull else None
        chunks = getattr(batch, "chunks", None)
        if chunks is not None:  # an instance set: one command per drawn chunk (module docstring)
            lv = self.levels.get(batch.key)
            rows = np.zeros(0, np.int64) if lv is None else np.flatnonzero(lv >= 0)
            if planes is not None and len(rows):
                rows = rows[boxes_visible(planes, chunks.lo[rows], chunks.hi[rows])]
            cmd = np.zeros((len(rows), 5), np.uint32)
            cmd[:, 0] = chunks.lod_count[lv[rows]] if len(rows) else 0
            cmd[:, 1] = chunks.counts[rows]
            cmd[:, 2] = chunks.lod_first[lv[rows]] if len(rows) else 0
            cmd[:, 4] = chunks.starts[rows]
            return cmd
        lods = batch.lods
        if lods is not None:
            k = len(lods.first)
            lv = self.levels.get(batch.key)
            lv = np.zeros(k, np.int64) if lv is None else lv
            keep = np.ones(k, bool) if planes is None else boxes_visible(planes, lods.lo, lods.hi)
            rows = np.flatnonzero(keep)
            cmd = np.zeros((len(rows), 5), np.uint32)
            cmd[:, 0] = lods.count[rows, lv[rows]]
            cmd[:, 1] = 1
            cmd[:, 2] = lods.first[rows, lv[rows]]
            return cmd
        if planes is None or batch.inst_lo is None:
            return None
        keep = boxes_visible(planes, batch.inst_lo, batch.inst_hi)
        if keep.all():
            return None
        rows = np.flatnonzero(keep)
        cmd = np.zeros((len(rows), 5), np.uint32)
        cmd[:, 0] = batch.index_count
        cmd[:, 1] = 1
        cmd[:, 4] = rows
        return cmd

    def indirect_buffer(self, ctx, cmd: np.ndarray):
        """A buffer holding ``cmd`` (kept and grown; orphaned before each write so earlier draws keep theirs)."""
        data = np.ascontiguousarray(cmd, np.uint32).tobytes()
        buf = self._buffers.get(id(ctx))
        if buf is None or buf.size < len(data):
            if buf is not None:
                buf.release()
            buf = self._buffers[id(ctx)] = ctx.buffer(reserve=max(len(data), 4096))
        else:
            buf.orphan()
        buf.write(data)
        return buf

    def release(self):
        for b in self._buffers.values():
            b.release()
        self._buffers.clear()
