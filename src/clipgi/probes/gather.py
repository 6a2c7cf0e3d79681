"""More bounces without more rays: iterating the bounce over recorded probe rays (config.teleport_gather_passes;
issue 14, "bounces that do not depend on the view", in the frames right after a teleport).

A probe ray that hits returns what leaves the surface there (clipgi.probes.bounce): L_r = D_r + A_r / pi x E(k_r),
with D_r what the voxels hold along the ray (direct light and emission, composited, the sky beyond), A_r the albedo
the walk composited and E(k_r) the irradiance volume's current value on the voxel face k_r the ray entered. A
probe's six faces are then

    P_f = C_f + sum_r Wb[r, f] A_r / pi E(k_r),        C_f = sum_r W[r, f] D_r

(W, Wb the face weights of the direct light and of the bounce, clipgi.probes.update), and E(k) is a fixed weighted
mean of the probes around face k (face_irradiance: trilinear over the finest cascade holding it, the plane and cross
tests). So the probes near geometry and the faces their rays hit form one linear system, P = C + B E(P), and
tracing every probe once more is one Jacobi step of it: one more bounce everywhere, at the cost of the march.

Recording k_r and A_r in one trace (clipgi.probes.update.trace_probes(record=True)) makes every further step two
gathers instead:

1. E at each distinct recorded face, from the probes as they are now (face_irradiance, once per face);
2. every recorded probe's faces from its C and those E (its values replaced, its weight state kept).

It is the same fixed point with the same rays: the march, the nudges and the burial tests are done once. A step
costs the distinct faces' reads (probes.bounce: six short voxel walks each) plus one multiply-add per ray, so
several bounces cost about what one re-trace does (GI._teleport: the first frame of a scene whose light needs many
bounces, an interior of albedo 0.8 needs ~1 / (1 - 0.8) = 5x the single bounce). The recorded rays are kept only
for the probes near geometry (those surfaces are shaded with) and only while the teleport runs: 20 bytes a ray.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import pjit, prange
from ..packing import encode_rgb9e5
from .bounce import bounce_key_face, face_irradiance
from .nudge import NUDGE_DIRECTIONS
from .update import STATUS_BURIED, bounce_weights
from ..trace.directions import probe_ray_set
from .volume import FACE_COUNT


@pjit
def face_irradiance_kernel(face_keys, faces, weight, nudge, p_origins, p_cell_sizes, p_res, sky_cube, normal_bias,
                           alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs, out):
    """out[k] = E (RGB) on recorded bounce face face_keys[k] (probes.bounce.bounce_face's key), read at its centre
    from the irradiance volume as it is now (probes.bounce.face_irradiance)."""
    for k in prange(face_keys.shape[0]):
        face, cx, cy, cz = bounce_key_face(face_keys[k], v_origins, v_cell_sizes, v_res)
        r, g, b = face_irradiance(cx, cy, cz, face, faces, weight, nudge, p_origins, p_cell_sizes, p_res, sky_cube,
                                  normal_bias, alpha, v_origins, v_cell_sizes, v_res, nudge_min, nudge_dirs)
        out[k, 0], out[k, 1], out[k, 2] = r, g, b


@pjit
def gather_probes_kernel(ids, face_index, albedo, bweights, face_e, const, status, faces):
    """Each recorded probe i (not buried): faces = const[i] + sum_r Wb[r, f] A_r / pi E[face_index[i, r]]
    (face_index -1: the ray carries no bounce), written packed in place."""
    s = 1.0 / math.pi
    for i in prange(ids.shape[0]):
        if status[i] == STATUS_BURIED:
            continue
        c, sx, sy, sz = ids[i, 0], ids[i, 1], ids[i, 2], ids[i, 3]
        for f in range(FACE_COUNT):
            r = const[i, f, 0]
            g = const[i, f, 1]
            b = const[i, f, 2]
            for j in range(face_index.shape[1]):
                k = face_index[i, j]
                w = bweights[j, f]
                if k < 0 or w <= 0.0:
                    continue
                ws = w * s
                r += ws * albedo[i, j, 0] * face_e[k, 0]
                g += ws * albedo[i, j, 1] * face_e[k, 1]
                b += ws * albedo[i, j, 2] * face_e[k, 2]
            faces[c, sx, sy, sz, f] = encode_rgb9e5(r, g, b)


class BounceRecord:
    """The recorded probe rays of one teleport pass (trace_probes(record=True) outputs, appended chunk by chunk;
    one ray count for all)."""

    def __init__(self, ray_count: int):
        self.ray_count = int(ray_count)
        self._parts = []

    def add(self, ids, out) -> None:
        """Append a traced chunk: its probe ids (N, 4) and trace_probes' output dict (with "keys")."""
        if out["keys"].shape[1] != self.ray_count:
            raise ValueError(f"a BounceRecord holds {self.ray_count}-ray traces, got {out['keys'].shape[1]}")
        const = out["traced"] - out["bounce"]
        self._parts.append((np.asarray(ids, np.int64), out["keys"], out["albedo"], const, out["status"]))

    def __len__(self) -> int:
        return sum(len(p[0]) for p in self._parts)

    def nbytes(self) -> int:
        return sum(sum(a.nbytes for a in p) for p in self._parts)

    def arrays(self):
        """(ids, keys, albedo, const, status), the chunks concatenated (and the chunks released)."""
        parts, self._parts = self._parts, []
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(5))


def gather_bounces(volume, voxels, record: BounceRecord, passes: int, sky_cube, config=None) -> dict:
    """Run ``passes`` Jacobi steps of the bounce (module docstring) over ``record`` in place on ``volume`` (the
    IrradianceVolume the record was traced from) through ``voxels`` (a VoxelVolume keeping albedo, as traced).
    Returns {"probes": recorded probes, "faces": distinct bounce faces, "passes": passes}."""
    passes = int(passes)
    if passes < 0:
        raise ValueError(f"passes must be >= 0, got {passes}")
    if not len(record) or passes == 0:
        return {"probes": len(record), "faces": 0, "passes": 0}
    cfg = volume.config if config is None else config
    ids, keys, albedo, const, status = record.arrays()
    flat = keys.reshape(-1)
    hit = flat >= 0
    face_keys, inverse = np.unique(flat[hit], return_inverse=True)
    face_index = np.full(flat.shape, -1, np.int32)
    face_index[hit] = inverse
    face_index = face_index.reshape(keys.shape)
    del flat, hit, inverse, keys
    _dirs, fw = probe_ray_set(record.ray_count, cfg.ray_group_size, None)
    bw = bounce_weights(fw, cfg.bounce_ray_stride)
    faces, weight, p_origins, p_cell_sizes, p_res = volume.kernel_args()
    _radiance, alpha, v_origins, v_cell_sizes, v_res = voxels.kernel_args()
    cube = np.ascontiguousarray(sky_cube, np.float64).reshape(FACE_COUNT, 3)
    face_e = np.empty((len(face_keys), 3), np.float64)
    for _ in range(passes):
        face_irradiance_kernel(face_keys, faces, weight, volume.nudge, p_origins, p_cell_sizes, p_res, cube,
                               float(cfg.normal_bias_cells), alpha, v_origins, v_cell_sizes, v_res,
                               float(cfg.probe_nudge_min_voxels), NUDGE_DIRECTIONS, face_e)
        gather_probes_kernel(ids, face_index, albedo, bw, face_e, const, status, faces)
    log = getattr(volume, "changes", None)
    if log is not None:
        log.mark_ids(ids)
    return {"probes": len(ids), "faces": len(face_keys), "passes": passes}
