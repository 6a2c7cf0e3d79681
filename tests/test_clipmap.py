"""Toroidal clipmap addressing: scrolling exposes exactly the new cells, storage wraps."""

import numpy as np
import pytest

from clipgi.clipmap import Clipmap, finest_cascade, wrap


def cells_of(c: Clipmap, cascade: int) -> set:
    o = c.origins[cascade]
    r = c.resolution
    return {(x, y, z) for x in range(o[0], o[0] + r[0]) for y in range(o[1], o[1] + r[1])
            for z in range(o[2], o[2] + r[2])}


def slab_cells(slabs, cascade):
    out = []
    for s in slabs:
        if s.cascade != cascade:
            continue
        out += [(x, y, z) for x in range(s.lo[0], s.hi[0]) for y in range(s.lo[1], s.hi[1])
                for z in range(s.lo[2], s.hi[2])]
    return out


def test_first_recenter_exposes_everything():
    c = Clipmap((8, 4, 6), 0.5, 2, 3, 1)
    slabs = c.recenter((10.2, -3.0, 100.0))
    assert {s.cascade for s in slabs} == {0, 1}
    assert sum(s.cell_count for s in slabs) == 2 * 8 * 4 * 6
    lo, hi = c.bounds(0)
    assert np.all(lo <= [10.2, -3.0, 100.0]) and np.all(hi > [10.2, -3.0, 100.0])


@pytest.mark.parametrize("seed", range(5))
def test_scroll_exposes_exactly_new_cells(seed):
    rng = np.random.default_rng(seed)
    c = Clipmap((8, 4, 8), 1.0, 2, 2, 1)
    c.recenter((0.0, 0.0, 0.0))
    for _ in range(20):
        before = [cells_of(c, k) for k in range(2)]
        slabs = c.recenter(rng.uniform(-12, 12, 3))
        for k in range(2):
            new = slab_cells(slabs, k)
            after = cells_of(c, k)
            assert len(new) == len(set(new)), "slabs overlap"
            assert set(new) == (after - before[k] if len(after - before[k]) < len(after) else after) \
                or set(new) == after - before[k]


def test_hysteresis():
    c = Clipmap((8, 4, 8), 1.0, 1, 3, scroll_cells=4)
    c.recenter((0.0, 0.0, 0.0))
    assert c.recenter((3.5, 0.0, 0.0)) == []
    assert c.recenter((4.5, 0.0, 0.0)) != []


def test_storage_index_wraps_negative_cells():
    c = Clipmap((8, 4, 8), 1.0, 1)
    np.testing.assert_array_equal(c.storage_index([-1, -5, 17]), [7, 3, 1])
    assert wrap(-1, 8) == 7 and wrap(-8, 8) == 0 and wrap(9, 8) == 1


def test_finest_cascade_far_from_origin():
    c = Clipmap((16, 8, 16), 0.25, 3, 3, 1)
    p = np.array([30_000.3, 12.1, -25_000.7])  # 64 km world: integer cells keep this exact
    c.recenter(p)
    o, h, r = c.kernel_args()
    assert finest_cascade(*p, o, h, r, 1.0) == 0
    assert finest_cascade(*(p + [3.0, 0, 0]), o, h, r, 1.0) == 1
    assert finest_cascade(*(p + [1e5, 0, 0]), o, h, r, 1.0) == -1
