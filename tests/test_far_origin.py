"""Far from the origin (issue 17): the same scene shifted by (1,000,000 m, 0, 1,000,000 m) gives the same
irradiance.

float32 at 1e6 m has 6.25 cm steps, so nothing may carry far world positions in float32: the clipmaps place
their cascades by integer world cells (clipgi.clipmap), the voxelizer and the numba kernels work in float64, the
rasterizer draws relative to a render origin near the camera (clipgi.render.renderer.REBASE_DISTANCE; the
g-buffer carries it as GBuffer.origin) and Embree's triangles are kept relative to their own centre
(TriangleOccluder.origin). Before the render origin, the shifted room's g-buffer positions were off by up to
2.5 m and the GI irradiance by 2.0 % on average (14 % at worst) after 6 frames.

The room is built so that shifting it changes nothing but the numbers: its meshes keep object-space vertices
and take the shift in their float64 transform, every cell size is a power of two (0.125 m voxels, 0.25 m probes,
ratio 2), so 1e6 m is a whole number of cells of every cascade and both runs see the same grids, and the same
seed draws the same samples. What is left is rounding: measured 0.02 % mean, 0.08 % worst point, over 6 frames.
"""

from __future__ import annotations

import numpy as np
import pytest

import clipgi
from clipgi.clipmap import Clipmap
from clipgi.scenes import shapes

SHIFT = np.array([1.0e6, 0.0, 1.0e6])
FRAMES = 6
# compact clipmaps of power-of-two cells (the module docstring says why)
CONFIG = dict(voxel_resolution=(32, 16, 32), probe_resolution=(16, 8, 16), voxel_cell_size=0.125,
              probe_cell_size=0.25, voxel_ratio=2, probe_ratio=2, gbuffer_size=(96, 64), feedback_pixels=1024)
MEAN_REL = 0.01  # the 1 %
POINT_REL = 0.03  # any one point: 3 % (measured 0.08 %)
IMAGE_REL = 0.01  # the rendered image (direct + indirect), mean relative difference over lit pixels


def room(offset):
    """A 3.5 m room of 25 cm walls with a door in the north wall, on a ground slab, sun and sky; the camera
    inside. Every mesh is placed by translate(offset)."""
    s = clipgi.Scene("far room")
    t = shapes.translate(offset)

    def add(lo, hi, albedo):
        b = shapes.box(lo, hi)
        s.add_mesh(b.vertices, b.faces, albedo=albedo, transform=t)

    add((-8, -0.5, -8), (8, 0, 8), (0.3, 0.3, 0.3))  # ground
    add((-2, 0, -2), (2, 0.25, 2), (0.5, 0.5, 0.5))  # floor
    add((-2, 2.75, -2), (2, 3.0, 2), (0.5, 0.5, 0.5))  # ceiling
    add((-2, 0.25, -2), (-1.75, 2.75, 2), (0.7, 0.3, 0.3))  # west
    add((1.75, 0.25, -2), (2, 2.75, 2), (0.3, 0.7, 0.3))  # east
    add((-1.75, 0.25, -2), (1.75, 2.75, -1.75), (0.6, 0.6, 0.6))  # south
    add((-1.75, 0.25, 1.75), (-0.5, 2.75, 2), (0.6, 0.6, 0.6))  # north, left of the door
    add((0.5, 0.25, 1.75), (1.75, 2.75, 2), (0.6, 0.6, 0.6))  # north, right of the door
    s.sun = clipgi.Sun.from_angles(40.0, 10.0, 50.0)  # shines in through the door
    s.sky = clipgi.UniformSky((1.0, 1.2, 1.5))
    cam = clipgi.Camera(np.add((-1.0, 1.5, -1.0), offset), np.add((0.5, 0.8, 1.5), offset), fov_deg=80,
                        width=96, height=64)
    return s, cam


def sample_points():
    rng = np.random.default_rng(3)
    p = rng.uniform((-1.5, 0.5, -1.5), (1.5, 2.5, 1.5), (24, 3))
    n = rng.normal(size=(24, 3))
    return p, n / np.linalg.norm(n, axis=1, keepdims=True)


def test_clipmap_origins_are_integer_cells_far_away():
    """Cascade origins are int64 world cells: at 1e6 m the cascade box is exactly the one at the origin moved
    by whole cells, and a point keeps its cell."""
    cm = Clipmap((32, 16, 32), 0.125, 3, ratio=2)
    near = Clipmap((32, 16, 32), 0.125, 3, ratio=2)
    p = np.array([0.3, 1.1, -0.7])
    cm.recenter(p + SHIFT)
    near.recenter(p)
    assert cm.origins.dtype == np.int64
    np.testing.assert_array_equal(cm.origins - near.origins, (SHIFT / cm.cell_sizes[:, None]).astype(np.int64))
    assert cm.contains(0, (p + SHIFT)[None])[0]


@pytest.mark.gl
def test_far_gbuffer_positions_keep_their_millimetres(gl_context):
    """The shifted room's g-buffer, world = GBuffer.origin + position in float64, matches the room at the
    origin pixel for pixel within 1 mm (float32 world positions would be 6 cm steps), and so does its depth."""
    renderer = clipgi.Renderer(gl_context)
    s0, c0 = room(np.zeros(3))
    s1, c1 = room(SHIFT)
    a, b = renderer.render_gbuffer(s0, c0), renderer.render_gbuffer(s1, c1)
    assert a.origin is None and b.origin is not None
    m = a.mask & b.mask
    assert m.mean() > 0.9 and (a.mask == b.mask).mean() > 0.999
    err = np.abs(b.world_position()[m] - SHIFT - a.position[m])
    print(f"far g-buffer: position error max {err.max() * 1e3:.3f} mm, mean {err.mean() * 1e3:.4f} mm")
    assert err.max() < 1e-3
    assert np.abs(b.depth[m] - a.depth[m]).max() < 1e-3
    direct = np.abs(b.direct_irradiance[m] - a.direct_irradiance[m]).sum(1).mean()
    assert direct <= 0.01 * a.direct_irradiance[m].sum(1).mean()


@pytest.mark.gl
def test_far_from_the_origin_gives_the_same_irradiance(gl_context):
    """GI irradiance at the same room-relative points, 6 frames with seed 0, at the origin and at +1e6 m:
    mean relative difference <= 1 %, every point <= 3 %; the rendered image within 1 % too."""
    renderer = clipgi.Renderer(gl_context)
    pts, nrm = sample_points()
    out = {}
    for name, off in (("origin", np.zeros(3)), ("far", SHIFT)):
        scene, cam = room(off)
        gi = clipgi.GI(scene, "low", seed=0, renderer=renderer, **CONFIG)
        for _ in range(FRAMES):
            gi.update(cam)
        out[name] = (gi.irradiance(pts + off, nrm).astype(np.float64), gi.render(cam).astype(np.float64))
        state = [gi.probes.faces, gi.probes.weight, gi.voxels.alpha]
        assert all(np.isfinite(np.asarray(x, np.float64)).all() for x in state)
    (e0, img0), (e1, img1) = out["origin"], out["far"]
    assert e0.sum(1).min() > 0.05  # the points do see light
    rel = np.abs(e1 - e0).sum(1) / e0.sum(1)
    lit = img0.sum(-1) > 1e-3 * img0.sum(-1).max()
    img_rel = float(np.abs(img1 - img0).sum(-1)[lit].sum() / img0.sum(-1)[lit].sum())
    print(f"far origin (+1e6 m, {FRAMES} frames): irradiance mean relative difference {rel.mean() * 100:.3f} %, "
          f"max {rel.max() * 100:.3f} %; image {img_rel * 100:.3f} %")
    assert rel.mean() <= MEAN_REL
    assert rel.max() <= POINT_REL
    assert img_rel <= IMAGE_REL


def test_triangle_occluder_far_from_the_origin():
    """Embree is float32: the occluder keeps its triangles relative to their centre, so rays against a wall at
    1e6 m hit where they hit at the origin (float64 ray origins), to 0.1 mm."""
    wall = np.array([[[-1, 0, 0.5], [1, 0, 0.5], [0, 2, 0.5]]], np.float64)
    o = np.array([[0.0, 0.5, 0.0], [0.2, 0.4, 0.4999], [0.3, 1.9, 0.0]])
    d = np.tile([0.0, 0.0, 1.0], (3, 1))
    from clipgi.trace.embree import TriangleOccluder

    near, far = TriangleOccluder(wall, threads=1), TriangleOccluder(wall + SHIFT, threads=1)
    t0, _ = near.intersect(o, d, 10.0)
    t1, _ = far.intersect(o + SHIFT, d, 10.0)
    np.testing.assert_allclose(t1, t0, atol=1e-4)
    np.testing.assert_array_equal(far.occluded(o + SHIFT, d, np.full(3, 10.0)), near.occluded(o, d, np.full(3, 10.0)))
    assert np.all(np.isfinite(t0[:2])) and np.isinf(t0[2])  # the third ray passes beside the triangle
