"""Which storage cells of a clipmap array changed since someone last looked (for GPU mirrors).

The GPU frame pipeline (clipgi.render.irradiance_textures) keeps the irradiance volume and the voxel alpha as
3-D textures and updates them in place. To upload only what changed it reads a :class:`ChangeLog` that the GI
fills where it writes: whole boxes of world cells (scrolled slabs, re-voxelized slabs, edits) and single
storage cells (re-traced probes, feedback voxels). Marking costs a list append; the log keeps at most
``MAX_FLAT`` single cells and ``MAX_BOXES`` boxes between two takes, beyond which it collapses into
"everything changed" (a full upload), so a GI without a mirror never grows it without bound.
"""

from __future__ import annotations

import numpy as np

MAX_BOXES = 256


class ChangeLog:
    """ChangeLog(shape): changes of a (C, X, Y, Z) storage array, in storage coordinates."""

    def __init__(self, shape):
        self.shape = tuple(int(s) for s in shape)
        self.max_flat = max(int(np.prod(self.shape)) // 8, 1)  # more than an eighth of the cells: upload all
        self._all = True  # a new array: everything
        self._flat: list[np.ndarray] = []
        self._n_flat = 0
        self._boxes: list[tuple[int, tuple, tuple]] = []

    def mark_all(self) -> None:
        self._all, self._flat, self._n_flat, self._boxes = True, [], 0, []

    def mark_flat(self, flat) -> None:
        """Cells by flat C-order storage index into the (C, X, Y, Z) array."""
        if self._all:
            return
        f = np.asarray(flat, np.int64).reshape(-1)
        if len(f):
            self._flat.append(f)
            self._n_flat += len(f)
            if self._n_flat > self.max_flat:
                self.mark_all()

    def mark_ids(self, ids) -> None:
        """Cells by (N, 4) storage id rows (cascade, sx, sy, sz)."""
        if self._all:
            return
        a = np.asarray(ids, np.int64).reshape(-1, 4)
        if len(a):
            self.mark_flat(np.ravel_multi_index(tuple(a.T), self.shape))

    def mark_box(self, cascade: int, lo, hi) -> None:
        """World cells [lo, hi) of a cascade (e.g. a clipmap Slab; at most the resolution per axis)."""
        if self._all:
            return
        self._boxes.append((int(cascade), tuple(int(v) for v in lo), tuple(int(v) for v in hi)))
        if len(self._boxes) > MAX_BOXES:
            self.mark_all()

    def take(self) -> tuple[bool, np.ndarray, list]:
        """(everything?, unique flat indices, boxes (cascade, lo, hi)) since the last take, and forget them."""
        everything, flat, boxes = self._all, self._flat, self._boxes
        self._all, self._flat, self._n_flat, self._boxes = False, [], 0, []
        if everything:
            return True, np.zeros(0, np.int64), []
        return False, (np.unique(np.concatenate(flat)) if flat else np.zeros(0, np.int64)), boxes


def storage_boxes(lo, hi, res) -> list[tuple[tuple, tuple]]:
    """World box [lo, hi) (<= res per axis) -> the storage boxes [a, b) it covers under wrap addressing
    (up to 8: each axis may wrap once)."""
    per_axis = []
    for a in range(3):
        n = int(res[a])
        l, h = int(lo[a]), int(hi[a])
        if h <= l:
            return []
        if h - l >= n:
            per_axis.append([(0, n)])
            continue
        s = l % n
        e = s + (h - l)
        per_axis.append([(s, e)] if e <= n else [(s, n), (0, e - n)])
    return [((x[0], y[0], z[0]), (x[1], y[1], z[1])) for x in per_axis[0] for y in per_axis[1] for z in per_axis[2]]
