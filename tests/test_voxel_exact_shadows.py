"""Exact shadows at the voxels (config.voxel_sun_shadows / voxel_area_light_shadows "triangles",
clipgi.voxels.lighting): where nothing is in the way they light every voxel as the shadow rays through the voxels
do; where a wall thinner than a voxel has an opening they let the sun's whole patch through it, which the voxel
rays (a tunnel a voxel deep) do not."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clipgi
from clipgi.packing import decode_rgb9e5_array
from clipgi.scenes import shapes, thin_wall_room

Y = np.array([0.2126, 0.7152, 0.0722])
SMALL = dict(voxel_resolution=(48, 24, 48), probe_resolution=(24, 12, 24), gbuffer_size=(64, 36), feedback_pixels=0)


def _voxels_after_teleport(scene, camera, **kw):
    gi = clipgi.GI(scene, "medium", **SMALL, **kw)
    gi.update(camera)
    out = gi.voxels.radiance.copy(), gi.voxels
    gi.close()
    return out


def _floor(light: str):
    """A floor under the sun alone, or under a downward area light alone (so that nothing shadows it)."""
    s = clipgi.Scene(f"floor, {light}")
    f = shapes.box((-2.0, -0.2, -2.0), (2.0, 0.0, 2.0))
    s.add_mesh(f.vertices, f.faces, albedo=(0.5, 0.5, 0.5), normals=f.normals)
    if light == "lamp":
        lamp = np.array([[-0.3, 1.5, -0.3], [0.3, 1.5, -0.3], [0.3, 1.5, 0.3], [-0.3, 1.5, 0.3]])
        s.add_mesh(lamp, np.array([[0, 1, 2], [0, 2, 3]]), albedo=(0.0, 0.0, 0.0), emission=(5.0, 5.0, 5.0))
        s.sun = None
    else:
        s.sun = clipgi.Sun.from_angles(50.0, 30.0, irradiance=(80.0, 80.0, 80.0))
    s.sky = clipgi.UniformSky((0.0, 0.0, 0.0))
    return s


@pytest.mark.gl
@pytest.mark.parametrize("light", ["sun", "lamp"])
def test_exact_shadows_equal_voxel_shadows_where_nothing_is_in_the_way(light):
    """A floor under the sun, or under a downward area light, nothing else: both modes light every voxel alike (the
    exact area estimator takes the solid angle at the voxel centre and the same lattice points, the rays from the
    same starts; unoccluded, V = 1 either way): voxel radiance within 1e-3 relative (RGB9E5 rounding)."""
    s = _floor(light)
    cam = clipgi.Camera((0.0, 1.0, 1.5), (0.0, 0.0, 0.0), width=64, height=36)
    exact, vol = _voxels_after_teleport(s, cam, voxel_sun_shadows="triangles", voxel_area_light_shadows="triangles")
    plain, _ = _voxels_after_teleport(s, cam, voxel_sun_shadows="voxels", voxel_area_light_shadows="voxels")
    a, b = decode_rgb9e5_array(exact) @ Y, decode_rgb9e5_array(plain) @ Y
    lit = b > 1e-3
    assert lit.sum() > 200
    rel = np.abs(a[lit] - b[lit]) / b[lit]
    print(f"\n{lit.sum()} lit voxels: exact / voxel shadows, median relative difference {np.median(rel):.2e}, "
          f"worst {rel.max():.2e}; unlit in one mode only: {int(((a > 1e-3) != lit).sum())}")
    assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2
    assert ((a > 1e-3) != lit).sum() <= 0.01 * lit.sum()


@pytest.mark.gl
@pytest.mark.parametrize("mode", ["triangles", "voxels"])
def test_the_floor_patch_through_a_thin_wall_window(mode):
    """The thin-wall room (10 cm walls, 25 cm voxels at medium), sun at 45 degrees through its 1.2 x 1.2 m window:
    the light its floor voxels hold, sum of L h^2 over the floor's voxel layer, against the analytic patch
    rho / pi E_sun A_window |d.z|. Exact shadows: within 20 % (a patch of ~22 voxels lit or not by the 2 x 2 rays
    across each face); through the voxels the window is a tunnel a voxel deep: under 70 % (it held 51 %)."""
    scene = thin_wall_room(window=True)
    m = scene.metadata
    cam = clipgi.Camera((0.0, 1.6, -2.5), (0.0, 1.2, 2.0), width=64, height=36)
    radiance, vol = _voxels_after_teleport(scene, cam, voxel_sun_shadows=mode)
    o, h, res = vol.clipmap.kernel_args()
    hc = float(h[0])
    L = decode_rgb9e5_array(radiance[0]) @ Y
    idx = [o[0, k] + ((np.arange(res[k]) - o[0, k]) % res[k]) for k in range(3)]
    wx, wy, wz = np.meshgrid(*idx, indexing="ij")
    lo, hi = m["interior_lo"], m["interior_hi"]
    floor = ((wx + 0.5) * hc > lo[0]) & ((wx + 0.5) * hc < hi[0]) & ((wz + 0.5) * hc > lo[2]) & \
        ((wz + 0.5) * hc < hi[2]) & (wy == math.floor(lo[1] / hc - 1e-9))
    held = float(L[floor].sum()) * hc * hc
    d = np.asarray(scene.sun.direction, float)
    d /= np.linalg.norm(d)
    wlo, whi = m["window"]
    area = (whi[0] - wlo[0]) * (whi[1] - wlo[1])
    rho = float(np.asarray(scene.meshes[m["mesh_ids"]["floor"]].material.base_color) @ Y)
    want = rho / math.pi * float(np.asarray(scene.sun.irradiance) @ Y) * area * abs(d[2])
    print(f"\n{mode}: the floor's voxels hold {held:.2f} of the patch's {want:.2f} W/sr ({held / want:.2f})")
    if mode == "triangles":
        assert held == pytest.approx(want, rel=0.2)
    else:
        assert held < 0.7 * want


def _sun_rows(starts, normals, sun_dir, triangles, samples):
    """sun_visibility on hand-made shadow_io rows (start, face axis + 1, n) against ``triangles``, h = 0.25 m."""
    from types import SimpleNamespace

    from clipgi.trace.embree import TriangleOccluder, embree_available
    from clipgi.voxels.lighting import SHADOW_IO_COLUMNS, sun_visibility

    if embree_available():
        pytest.skip(embree_available())
    io = np.zeros((len(starts), SHADOW_IO_COLUMNS))
    io[:, :3] = starts
    io[:, 3] = np.argmax(np.abs(normals), axis=1) + 1.0
    io[:, 4:7] = normals
    d = np.asarray(sun_dir, float) / np.linalg.norm(sun_dir)
    args = SimpleNamespace(sun_occluder=TriangleOccluder(np.asarray(triangles, float)), sun_samples=samples,
                           sun_dir=d, shadow_bias=0.25, sun_closed_voxels=False)
    sun_visibility(io, args, 0.25)
    return io[:, 3]


def _quad(x0, x1, y, z0, z1):
    """Two triangles of the horizontal rectangle [x0, x1] x [z0, z1] at height y."""
    a, b, c, d = (x0, y, z0), (x1, y, z0), (x1, y, z1), (x0, y, z1)
    return [[a, b, c], [a, c, d]]


@pytest.mark.parametrize("samples", [1, 4])
def test_sun_rays_start_on_the_surface_not_a_voxel_in_front(samples):
    """A floor 2 cm above the bottom of its 25 cm voxel (off the grid), and a slab from 35 to 50 cm up beyond
    x = 0.4 m; sun up and along +x at 45 degrees. From the floor the ray passes under the slab's edge and into it:
    dark. From the start half a voxel out of the voxel's centre (31 cm up) it passed over the slab: the voxel was
    lit. Moved onto the floor the start sees what the floor sees."""
    slab = _quad(0.4, 3.0, 0.35, -1.0, 1.0) + _quad(0.4, 3.0, 0.5, -1.0, 1.0)
    floor = _quad(-2.0, 0.3, 0.02, -1.0, 1.0)
    start = np.array([[0.125, 0.125 + 0.125 + 0.0625, 0.125]])  # voxel centre + n (h / 2 + bias)
    v = _sun_rows(start, np.array([[0.0, 1.0, 0.0]]), (1.0, 1.0, 0.0), floor + slab, samples)
    assert v[0] == 0.0
    open_sky = _sun_rows(start, np.array([[0.0, 1.0, 0.0]]), (-1.0, 1.0, 0.0), floor + slab, samples)
    assert open_sky[0] == 1.0  # the other way nothing is in the way


def test_sun_samples_past_the_surface_edge_do_not_count():
    """A floor ending at x = 0.125 m, half way across its voxel [0, 0.25], under a roof that covers it exactly
    (x < 0.125, 1 m up); sun nearly overhead. Of the 2 x 2 samples across the voxel's top face, the two over the
    floor are shadowed, and the two past its edge hold no surface and would see the sun beside the roof: they do
    not count, V = 0 (it read 1/2). A face with no surface under any sample keeps every sample: V = 1."""
    floor = _quad(-2.0, 0.125, 0.1, -1.0, 1.0)
    roof = _quad(-2.0, 0.125, 1.0, -1.0, 1.0)
    n = np.array([[0.0, 1.0, 0.0]] * 2)
    starts = np.array([[0.125, 0.3125, 0.125], [1.125, 0.3125, 0.125]])
    v = _sun_rows(starts, n, (0.0, 1.0, 0.0), floor + roof, 4)
    assert v[0] == 0.0 and v[1] == 1.0


def _lamp_floor(kind: str):
    """A 4 x 4 m slab whose top (y = 0.02) lies 10.5 cm under its voxels' centres (25 cm voxels), a point or spot
    light 0.6 m over it, nothing else lit."""
    s = clipgi.Scene(f"floor under a {kind} light")
    f = shapes.box((-2.0, -0.3, -2.0), (2.0, 0.02, 2.0))
    s.add_mesh(f.vertices, f.faces, albedo=(0.5, 0.5, 0.5), normals=f.normals)
    s.sun = None
    s.sky = clipgi.UniformSky((0.0, 0.0, 0.0))
    if kind == "point":
        s.add_point_light((0.1, 0.62, -0.05), (20.0, 20.0, 20.0))
    else:
        s.add_spot_light((0.1, 0.62, -0.05), (0.3, -1.0, 0.0), (20.0, 20.0, 20.0), inner_angle_deg=25.0,
                         outer_angle_deg=50.0)
    return s


@pytest.mark.parametrize("kind", ["point", "spot"])
def test_point_and_spot_lights_light_the_real_surface_under_each_voxel(kind):
    """config.voxel_punctual_light_shadows "triangles": a floor voxel's direct light is I f cos / d^2 taken on the
    real surface under its face's centre (lighting.punctual_exact_irradiance), within RGB9E5 rounding; "voxels"
    takes it from the voxel centre, 10.5 cm above the surface here (up to 1.5x as bright under the lamp)."""
    s = _lamp_floor(kind)
    cam = clipgi.Camera((0.0, 1.0, 1.5), (0.0, 0.0, 0.0), width=64, height=36)
    exact, vol = _voxels_after_teleport(s, cam, voxel_punctual_light_shadows="triangles")
    plain, _ = _voxels_after_teleport(s, cam, voxel_punctual_light_shadows="voxels")
    o, h, r = vol.clipmap.kernel_args()
    light = (list(s.point_lights.values()) + list(s.spot_lights.values()))[0]
    lp = np.asarray(light.position, float)
    # the floor's top voxels (y in [0, 0.25)) within 1.2 m of the light's foot, away from the slab's edges
    xs = np.arange(-1.125, 1.2, 0.25) + 0.1
    pts = np.array([(x, 0.125, z) for x in np.floor(xs / h[0]) * h[0] + 0.125 for z in np.arange(-1.125, 1.2, 0.25)])
    w = np.floor(pts / h[0]).astype(int)
    st = np.mod(w, r)
    surf = np.c_[pts[:, 0], np.full(len(pts), 0.02), pts[:, 2]]  # the real surface under each voxel's centre
    d = lp - surf
    dist = np.linalg.norm(d, axis=1)
    f = 1.0 if kind == "point" else light.falloff(-(d / dist[:, None]) @ (np.asarray(light.direction) /
                                                                         np.linalg.norm(light.direction)))
    want = 0.5 / math.pi * 20.0 * f * (d[:, 1] / dist) / dist ** 2
    got = decode_rgb9e5_array(exact[0][st[:, 0], st[:, 1], st[:, 2]]).mean(1) / (vol.alpha[0][st[:, 0], st[:, 1], st[:, 2]] / 255.0)
    old = decode_rgb9e5_array(plain[0][st[:, 0], st[:, 1], st[:, 2]]).mean(1) / (vol.alpha[0][st[:, 0], st[:, 1], st[:, 2]] / 255.0)
    lit = want > 0.05 * want.max()
    print(f"\n{lit.sum()} floor voxels: exact / analytic {np.median(got[lit] / want[lit]):.4f} "
          f"(worst {np.max(np.abs(got[lit] / want[lit] - 1)):.2e}); from the voxel centre "
          f"{np.median(old[lit] / want[lit]):.3f} (max {np.max(old[lit] / want[lit]):.3f})")
    assert lit.sum() > 20
    np.testing.assert_allclose(got[lit], want[lit], rtol=5e-3)  # RGB9E5: 9-bit mantissas
    assert np.max(old[lit] / want[lit]) > 1.2  # the centre is nearer the light: what the exact rays fix
