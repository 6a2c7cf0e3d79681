"""The irradiance volume: nested clipmaps of HL2 ambient cubes (seed: "Irradiance map").

Per probe: six RGB irradiances, one per face of the ambient cube -- the value of face +-a is the
irradiance E on a surface whose normal is +-a -- packed RGB9E5 in ``faces`` (C, px, py, pz, 6) uint32, face
order +x, -x, +y, -y, +z, -z; and a uint8 convergence weight / state in ``weight`` (C, px, py, pz).
Probe of world cell w of cascade c sits at the cell centre (w + 0.5) * h_c. Storage is toroidal
(index = w mod res), see clipgi.clipmap.
"""

from __future__ import annotations

import numpy as np

from ..changelog import ChangeLog
from ..clipmap import Clipmap
from ..config import GIConfig

FACE_COUNT = 6
# Weight states on the 0..255 scale (notes: "0 empty, ~1/255 copied, ~2/255 first raycast, ~3/255 valid,
# 1.0 converged").
WEIGHT_EMPTY = 0
WEIGHT_COPIED = 1  # values copied from the coarser cascade: "not really computed"
WEIGHT_FIRST_RAYCAST = 2  # traced once with a few rays (new probes)
WEIGHT_VALID = 3
WEIGHT_SKY_CHANGED = 4  # notes: a sky change resets every weight to ~4/255, values kept
WEIGHT_CONVERGED = 255
# Probe whose centre is buried in solid voxels (engineer B): its values mean nothing, the sampler and the
# copy-from-coarser skip it like an empty probe; blended weights never take this value (they skip to 253).
WEIGHT_BURIED = 254


class IrradianceVolume:
    def __init__(self, config: GIConfig):
        self.config = config
        self.clipmap = Clipmap(config.probe_resolution, config.probe_cell_size, config.probe_cascades,
                               config.probe_ratio, config.probe_scroll_cells)
        c, (px, py, pz) = config.probe_cascades, config.probe_resolution
        self.faces = np.zeros((c, px, py, pz, FACE_COUNT), np.uint32)
        self.weight = np.zeros((c, px, py, pz), np.uint8)
        # where each probe's rays really start: 0 = its centre, else a clipgi.probes.nudge code (direction and
        # distance of the nudge out of solid voxels). The sampler tests visibility to that point, so a probe in
        # a wall only serves the side it was nudged to.
        self.nudge = np.zeros((c, px, py, pz), np.uint8)
        # which probes' faces / weight / nudge changed since the GPU mirror last looked (clipgi.changelog)
        self.changes = ChangeLog(self.weight.shape)

    def kernel_args(self):
        """(faces, weight, origins, cell_sizes, resolution) -- what sampling / update kernels take."""
        o, h, r = self.clipmap.kernel_args()
        return self.faces, self.weight, o, h, r

    def memory_bytes(self) -> int:
        return int(self.faces.nbytes + self.weight.nbytes + self.nudge.nbytes)
