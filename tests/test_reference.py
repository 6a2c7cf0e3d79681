"""The Mitsuba 3 reference bridge: analytic irradiance, symmetry, cache, and conversion conventions.

Statistical assertions use the estimator's own standard error (checked for honesty against the scatter
across independent points) with a 4-sigma bound: a false failure has probability ~6e-5 per check.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

mi = pytest.importorskip("mitsuba", reason='needs the reference extra: pip install "clipgi[reference]"')

from clipgi import Camera, EnvironmentSky, Scene, Sun, Texture, UniformSky
from clipgi.reference import cache as ref_cache
from clipgi.reference import images as ref_images
from clipgi.reference import irradiance as ref_irr
from clipgi.reference import reference_image, reference_irradiance, select_variant, to_mitsuba
from clipgi.reference import variant as ref_variant

pytestmark = pytest.mark.mitsuba
SIGMA = 4.0


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    """Every test gets its own cache directory (never the user's)."""
    monkeypatch.setenv(ref_cache.CACHE_ENV, str(tmp_path / "cache"))


def quad(center, u, v):
    """Vertices and faces of the parallelogram center +- u +- v; front face (CCW) along u x v."""
    c, u, v = (np.asarray(a, np.float64) for a in (center, u, v))
    verts = np.array([c - u - v, c + u - v, c + u + v, c - u + v], np.float32)
    return verts, np.array([[0, 1, 2], [0, 2, 3]], np.int32)


def ground_scene(albedo, half_size=200.0):
    s = Scene("ground")
    # u = +x, v = -z: u x v = +y, so the front face points up.
    s.add_mesh(*quad((0, 0, 0), (half_size, 0, 0), (0, 0, -half_size)), albedo=albedo, name="ground")
    return s


def grid_points(n, y):
    rng = np.random.default_rng(7)
    xz = rng.uniform(-2, 2, (n, 2))
    return np.stack([xz[:, 0], np.full(n, y), xz[:, 1]], axis=1)


def mean_and_se(e, se):
    """Mean over points and its standard error (points are independent estimates)."""
    return e.mean(axis=0), np.sqrt((se.astype(np.float64) ** 2).sum(axis=0)) / len(e)


# ---------------------------------------------------------------------------------------------------
# NumPy references of the small array helpers the bridge uses
# ---------------------------------------------------------------------------------------------------

def cosine_directions(n, u):
    """Reference: build any orthonormal frame around n by Gram-Schmidt and map u the same way."""
    out = np.empty((len(n), 3))
    for i in range(len(n)):
        a = np.array([1.0, 0, 0]) if abs(n[i, 0]) < 0.9 else np.array([0, 1.0, 0])
        t = a - n[i] * (a @ n[i])
        t /= np.linalg.norm(t)
        b = np.cross(n[i], t)
        r, phi = math.sqrt(u[i, 0]), 2 * math.pi * u[i, 1]
        out[i] = r * math.cos(phi) * t + r * math.sin(phi) * b + math.sqrt(1 - u[i, 0]) * n[i]
    return out


def test_cosine_directions_distribution():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(20000, 3))
    n[:4] = [[0, 0, 1], [0, 0, -1], [0, 1, 0], [-1, 0, 0]]  # edge cases: poles of the branchless frame
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    u = rng.random((len(n), 2))
    d = ref_irr.cosine_directions(n, u)
    ref = cosine_directions(n, u)
    assert np.allclose(np.linalg.norm(d, axis=1), 1, atol=1e-12)
    # Same cos(theta) as the reference (the frame's rotation about n is arbitrary).
    assert np.allclose(np.sum(d * n, axis=1), np.sum(ref * n, axis=1), atol=1e-9)
    # Cosine density: E[cos] = 2/3, E[cos^2] = 1/2 (binomial-free: bounds from the known variances).
    c = np.sum(d * n, axis=1)
    assert abs(c.mean() - 2 / 3) < SIGMA * math.sqrt(1 / 2 - 4 / 9) / math.sqrt(len(c))
    t, b = ref_irr.tangent_frames(n)
    assert np.allclose(np.sum(t * n, axis=1), 0, atol=1e-9) and np.allclose(np.sum(b * n, axis=1), 0, atol=1e-9)
    assert np.allclose(np.cross(t, b), n, atol=1e-9)


# ---------------------------------------------------------------------------------------------------
# Variant selection
# ---------------------------------------------------------------------------------------------------

def test_select_variant_probe_and_override(monkeypatch):
    monkeypatch.delenv(ref_variant.VARIANT_ENV, raising=False)
    v = select_variant()
    assert v in ("llvm_ad_rgb", "scalar_rgb")
    monkeypatch.setenv(ref_variant.VARIANT_ENV, "scalar_rgb")
    assert select_variant() == "scalar_rgb"
    monkeypatch.setenv(ref_variant.VARIANT_ENV, "no_such_variant")
    with pytest.raises(ValueError, match="CLIPGI_MITSUBA_VARIANT"):
        select_variant()
    monkeypatch.setenv(ref_variant.VARIANT_ENV, "scalar_spectral")
    with pytest.raises(ValueError, match="_rgb"):
        select_variant()


def test_missing_mitsuba_says_how_to_install(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mitsuba", None)  # makes `import mitsuba` raise ImportError
    with pytest.raises(ImportError, match=r'pip install "clipgi\[reference\]"'):
        ref_variant.import_mitsuba()


# ---------------------------------------------------------------------------------------------------
# Analytic irradiance
# ---------------------------------------------------------------------------------------------------

def test_open_sky_over_ground():
    rho, sky = 0.4, np.array([1.0, 2.0, 0.5])
    s = ground_scene(rho)
    s.sky = UniformSky(sky)
    pts = grid_points(24, 0.05)
    up = np.tile([0.0, 1.0, 0.0], (len(pts), 1))
    e_up = reference_irradiance(s, pts, up, spp=256)
    # Facing up, every ray sees the sky: E = pi L exactly (within 1 %; the estimator has zero variance).
    print("E up / (pi L):", e_up.mean(axis=0) / (math.pi * sky))
    assert np.allclose(e_up, math.pi * sky, rtol=1e-2)
    # Facing down, every ray sees ground of radiance rho L (it is lit by the whole upper sky): E = pi rho L.
    # The plane's edge at 200 m leaves an uncovered cone of cosine-weighted measure (h/200)^2 ~ 6e-8.
    e_dn, se_dn = reference_irradiance(s, pts, -up, spp=2048, return_stderr=True)
    m, sem = mean_and_se(e_dn, se_dn)
    expected = math.pi * rho * sky
    print("E down:", m, "expected", expected, "+-", sem, "rel 3 sigma", 3 * sem / expected)
    assert np.all(3 * sem / expected < 0.01)
    assert np.all(np.abs(m - expected) < SIGMA * sem)
    # The standard error is honest: scatter across points agrees with the mean reported error.
    ratio = e_dn.std(axis=0, ddof=1) / np.sqrt((se_dn.astype(np.float64) ** 2).mean(axis=0))
    print("scatter / stderr:", ratio)
    assert np.all((ratio > 0.6) & (ratio < 1.6))


def test_sun_bounced_from_ground_only():
    rho, e_sun, elevation = 0.5, np.array([3.0, 2.0, 1.0]), 35.0
    s = ground_scene(rho)
    s.sun = Sun.from_angles(elevation, 20.0, irradiance=e_sun)
    pts = grid_points(24, 0.05)
    up = np.tile([0.0, 1.0, 0.0], (len(pts), 1))
    # Ground irradiance E_sun sin(el) -> radiance rho E_sun sin(el) / pi -> E below = rho E_sun sin(el).
    e_dn, se_dn = reference_irradiance(s, pts, -up, spp=1024, return_stderr=True)
    m, sem = mean_and_se(e_dn, se_dn)
    expected = rho * e_sun * math.sin(math.radians(elevation))
    print("bounced sun:", m, "expected", expected, "+-", sem)
    assert np.all(np.abs(m - expected) < SIGMA * sem + 1e-6 * expected)
    # Facing up there is nothing but the (delta, excluded) sun.
    e_up = reference_irradiance(s, pts, up, spp=64)
    assert np.all(e_up == 0.0)
    # ...unless the direct delta light is asked for: E_sun sin(el), unshadowed.
    e_up_direct = reference_irradiance(s, pts, up, spp=64, exclude_delta=False)
    assert np.allclose(e_up_direct, e_sun * math.sin(math.radians(elevation)), rtol=1e-5)


def box_room():
    """A closed 2 m box (x, z in [-1, 1], y in [0, 2]), walls facing in, symmetric under x -> -x: red left
    and right walls, grey floor / ceiling / front / back, a 0.6 m emitter under the ceiling, off-centre in z."""
    s = Scene("box")
    grey, red = (0.7, 0.7, 0.7), (0.6, 0.2, 0.1)
    walls = [((0, 0, 0), (1, 0, 0), (0, 0, -1), grey),   # floor, faces +y
             ((0, 2, 0), (1, 0, 0), (0, 0, 1), grey),    # ceiling, faces -y
             ((-1, 1, 0), (0, 0, 1), (0, 1, 0), red),    # x = -1, faces +x
             ((1, 1, 0), (0, 0, -1), (0, 1, 0), red),    # x = +1, faces -x
             ((0, 1, -1), (-1, 0, 0), (0, 1, 0), grey),  # z = -1, faces +z
             ((0, 1, 1), (1, 0, 0), (0, 1, 0), grey)]    # z = +1, faces -z
    for c, u, v, a in walls:
        s.add_mesh(*quad(c, u, v), albedo=a, double_sided=False)
    s.add_mesh(*quad((0, 1.99, 0.3), (0.3, 0, 0), (0, 0, 0.3)), albedo=0.0, emission=(10.0, 9.0, 8.0),
               double_sided=False, name="light")
    return s


def test_mirror_symmetric_room():
    s = box_room()
    rng = np.random.default_rng(3)
    k = 12
    p = np.stack([rng.uniform(0.1, 0.9, k), rng.uniform(0.2, 1.8, k), rng.uniform(-0.9, 0.9, k)], axis=1)
    n = rng.normal(size=(k, 3))
    mirror = np.array([-1.0, 1.0, 1.0])
    pts = np.concatenate([p, p * mirror])
    nrm = np.concatenate([n, n * mirror])
    e, se = reference_irradiance(s, pts, nrm, spp=2048, return_stderr=True)
    diff = e[:k] - e[k:]
    sd = np.sqrt(se[:k].astype(np.float64) ** 2 + se[k:].astype(np.float64) ** 2)
    z = diff / sd
    print("mirror z-scores: max |z| =", np.abs(z).max(), " E range", e.min(), e.max())
    assert np.all(e > 0)
    assert np.all(np.abs(z) < SIGMA)
    # The light is off-centre in z: a point under it sees more than its z-mirror (a real asymmetry).
    q = np.array([[0.0, 1.0, 0.5], [0.0, 1.0, -0.5]])
    eq, seq = reference_irradiance(s, q, [[0, 1, 0], [0, 1, 0]], spp=2048, return_stderr=True)
    assert eq[0, 0] - eq[1, 0] > SIGMA * math.hypot(seq[0, 0], seq[1, 0])


# ---------------------------------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------------------------------

def test_cache_returns_identical_without_rendering(monkeypatch, tmp_path):
    s = ground_scene(0.5)
    s.sky = UniformSky(1.0)
    pts = grid_points(4, 0.1)
    nrm = np.tile([0.0, -1.0, 0.0], (4, 1))
    e1, se1 = reference_irradiance(s, pts, nrm, spp=64, return_stderr=True)
    files = list(ref_cache.cache_dir().glob("irradiance-*.npz"))
    assert len(files) == 1 and files[0].parent == tmp_path / "cache"

    def boom(*a, **k):
        raise AssertionError("rendered although the result was cached")

    monkeypatch.setattr(ref_irr, "_render_irradiance", boom)
    e2, se2 = reference_irradiance(s, pts, nrm, spp=64, return_stderr=True)
    assert np.array_equal(e1, e2) and np.array_equal(se1, se2) and e2.dtype == np.float32
    # Anything that changes the light changes the key: these must render (and so hit `boom`).
    for change in (lambda: reference_irradiance(s, pts, nrm, spp=65),
                   lambda: reference_irradiance(s, pts, nrm, spp=64, seed=1),
                   lambda: reference_irradiance(s, pts + 0.01, nrm, spp=64)):
        with pytest.raises(AssertionError, match="rendered"):
            change()
    s.sky = UniformSky(1.5)
    with pytest.raises(AssertionError, match="rendered"):
        reference_irradiance(s, pts, nrm, spp=64)
    s.sky = UniformSky(1.0)
    assert np.array_equal(reference_irradiance(s, pts, nrm, spp=64), e1)
    # cache=False always renders.
    with pytest.raises(AssertionError, match="rendered"):
        reference_irradiance(s, pts, nrm, spp=64, cache=False)


def test_image_cache(monkeypatch):
    s = ground_scene(0.5)
    s.sky = UniformSky(1.0)
    cam = Camera((0, 1, 3), (0, 0, 0), width=8, height=6)
    a = reference_image(s, cam, spp=4)
    monkeypatch.setattr(ref_images, "_render_image", lambda *a, **k: pytest.fail("rendered twice"))
    b = reference_image(s, cam, spp=4)
    assert np.array_equal(a, b) and b.shape == (6, 8, 3) and b.dtype == np.float32


def test_progress_callback():
    s = ground_scene(0.5)
    s.sky = UniformSky(1.0)
    calls = []
    reference_irradiance(s, grid_points(5, 0.1), np.tile([0, 1.0, 0], (5, 1)), spp=10, chunk_rays=16,
                         cache=False, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (50, 50) and len(calls) == 4
    assert all(a[0] < b[0] for a, b in itertools.pairwise(calls))


# ---------------------------------------------------------------------------------------------------
# Conversion conventions: camera, textures, environment map, lights
# ---------------------------------------------------------------------------------------------------

def facing_quad(center, cam: Camera, half):
    """A quad at ``center`` whose front faces the camera (u = right, v = up: u x v = -forward)."""
    return quad(center, cam.right * half, cam.true_up * half)


def ray_hits_quad(origin, dirs, center, u, v):
    """Which of the rays (H, W, 3) from origin hit the parallelogram center +- u +- v."""
    nrm = np.cross(u, v)
    t = ((center - origin) @ nrm) / (dirs @ nrm)
    x = origin + t[..., None] * dirs - center
    a = (x @ u) / (u @ u)
    b = (x @ v) / (v @ v)
    return (t > 0) & (np.abs(a) <= 1) & (np.abs(b) <= 1)


def test_camera_not_mirrored():
    # An oblique camera, so that no axis coincidence can hide a sign error.
    cam = Camera((1.0, 2.0, 3.0), (-2.0, 1.0, -1.0), fov_deg=50, width=40, height=24)
    s = Scene("markers")
    centre = cam.position + 5.0 * cam.forward
    red_c = centre + 1.8 * cam.right
    green_c = centre + 1.0 * cam.true_up - 0.5 * cam.right
    s.add_mesh(*facing_quad(red_c, cam, 0.5), albedo=0.0, emission=(1.0, 0.0, 0.0), double_sided=False)
    s.add_mesh(*facing_quad(green_c, cam, 0.4), albedo=0.0, emission=(0.0, 1.0, 0.0), double_sided=False)
    img = reference_image(s, cam, spp=4)
    dirs = cam.pixel_directions().astype(np.float64)
    for ch, c, half in ((0, red_c, 0.5), (1, green_c, 0.4)):
        expected = ray_hits_quad(cam.position, dirs, c, cam.right * half, cam.true_up * half)
        got = img[..., ch] > 0.5
        iou = (expected & got).sum() / (expected | got).sum()
        print(f"channel {ch}: IoU with Camera.pixel_directions() = {iou:.3f}")
        assert iou > 0.8
    cols = np.nonzero(img[..., 0] > 0.5)[1]
    rows = np.nonzero(img[..., 1] > 0.5)[0]
    assert cols.mean() > cam.width / 2  # red, on the camera's right, on the right of the image
    assert rows.mean() < cam.height / 2  # green, above, in the upper rows (row 0 = top)


def test_texture_orientation_matches_clipgi_convention():
    # 8x8 texture: quadrants top-left red, top-right green, bottom-left blue, bottom-right white.
    px = np.zeros((8, 8, 3), np.float32)
    px[:4, :4] = (1, 0, 0)
    px[:4, 4:] = (0, 1, 0)
    px[4:, :4] = (0, 0, 1)
    px[4:, 4:] = (1, 1, 1)
    tex = Texture(px)
    cam = Camera((0, 0, 3), (0, 0, 0), fov_deg=60, width=32, height=32)
    s = Scene("textured")
    v, f = quad((0, 0, 0), (1, 0, 0), (0, 1, 0))  # front faces +z, the camera
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)  # v = 0 at the bottom edge
    s.add_mesh(v, f, uvs=uv, texture=tex, albedo=1.0)
    s.sky = UniformSky(1.0)  # radiance of the quad = texel reflectance x 1
    img = reference_image(s, cam, spp=32)
    dirs = cam.pixel_directions().astype(np.float64)
    # Pixels that see uv (u, v) on the quad; expected colour from clipgi's own Texture.sample.
    for u_, v_ in [(0.25, 0.75), (0.75, 0.75), (0.25, 0.25), (0.75, 0.25)]:
        world = np.array([2 * u_ - 1, 2 * v_ - 1, 0.0])
        d = (world - cam.position) / np.linalg.norm(world - cam.position)
        r, c = np.unravel_index(np.argmax(dirs @ d), dirs.shape[:2])
        expected = tex.sample(np.array([[u_, v_]]))[0, :3]
        got = img[r - 1:r + 2, c - 1:c + 2].mean(axis=(0, 1))  # 3x3 pixels, all inside one quadrant
        print(f"uv=({u_}, {v_}) pixel ({r}, {c}) = {got} expected {expected}")
        assert np.allclose(got, expected, atol=0.08)


def test_environment_map_directions_agree():
    rng = np.random.default_rng(1)
    h, w = 8, 16
    tex = Texture(rng.uniform(0.1, 2.0, (h, w, 3)))
    a = 0.7
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    sky = EnvironmentSky(tex, scale=(1.0, 2.0, 3.0), world_from_env=rot)
    s = Scene("env")
    s.sky = sky
    # The direction through every texel centre (clipgi's mapping inverted), rotated into the world.
    ii, jj = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    phi = ((jj + 0.5) / w - 0.5) * 2 * math.pi
    theta = (ii + 0.5) / h * math.pi
    e = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    d = e @ rot.T
    ref = sky.radiance_in(d)
    m = mi.load_dict(to_mitsuba(s))
    sampler = mi.load_dict({"type": "independent"})
    sampler.seed(0, len(d))
    ray = mi.Ray3f(mi.Point3f(np.zeros((3, len(d)), np.float32)), mi.Vector3f(np.ascontiguousarray(d.T, np.float32)))
    got = np.asarray(m.integrator().sample(m, sampler, ray)[0]).T
    print("env map max rel error at texel centres:", np.abs(got / ref - 1).max())
    assert np.allclose(got, ref, rtol=1e-4)


def plane_irradiance_expected(cam, light_pos, intensity, falloff, rho):
    """Radiance rho/pi * I * falloff * cos / d^2 seen through each pixel centre of a ground plane y = 0."""
    dirs = cam.pixel_directions().astype(np.float64)
    t = -cam.position[1] / dirs[..., 1]
    x = cam.position + t[..., None] * dirs
    to_l = np.asarray(light_pos) - x
    dist = np.linalg.norm(to_l, axis=-1)
    ldir = to_l / dist[..., None]
    radiance = rho / math.pi * intensity * falloff(ldir) * ldir[..., 1] / dist ** 2
    return np.repeat(radiance[..., None], 3, axis=-1)


def test_spot_and_point_lights():
    rho = 0.5
    cam = Camera((0, 6, 0.01), (0, 0, 0), fov_deg=70, width=40, height=40)
    spot_scene = ground_scene(rho, half_size=20)
    spot_scene.add_spot_light((0.5, 3.0, 0.0), (0.0, -1.0, 0.3), intensity=(20, 20, 20), inner_angle_deg=15,
                              outer_angle_deg=35)
    sl = next(iter(spot_scene.spot_lights.values()))
    img = reference_image(spot_scene, cam, spp=8, max_depth=2)  # direct light only
    exp = plane_irradiance_expected(cam, sl.position, 20.0,
                                    lambda ld: sl.falloff(-(ld @ np.asarray(sl.direction))), rho)
    err = np.abs(img - exp)
    print("spot: max |err| / max", err.max() / exp.max(), "mean", err.mean() / exp.max())
    # Box-filtered pixels vs. pixel-centre values: only pixels on the cone's steep edge differ noticeably.
    assert err.mean() < 0.01 * exp.max() and np.quantile(err, 0.95) < 0.03 * exp.max()

    # A point light with a radius is a glowing sphere; fully above the plane's horizon it irradiates exactly
    # like a point (I cos / d^2), so the same formula holds (up to sampling noise of the sphere).
    pt_scene = ground_scene(rho, half_size=20)
    pt_scene.add_point_light((0.3, 1.5, -0.2), intensity=(8, 8, 8), radius=0.1)
    img = reference_image(pt_scene, cam, spp=32, max_depth=2)
    exp = plane_irradiance_expected(cam, (0.3, 1.5, -0.2), 8.0, lambda ld: 1.0, rho)
    # Pixels that see the sphere itself (radiance I / (pi r^2)) are left out, with 1.5 pixels of margin.
    dirs = cam.pixel_directions().astype(np.float64)
    oc = np.array([0.3, 1.5, -0.2]) - cam.position
    pixel_angle = math.radians(cam.fov_deg) / cam.height
    miss = np.linalg.norm(np.cross(dirs, oc), axis=-1) > 0.1 + 1.5 * np.linalg.norm(oc) * pixel_angle
    sphere_px = img[~miss].max()  # the sphere covers about one pixel
    ratio = img[miss].sum() / exp[miss].sum()
    print("sphere point light: ground total / expected", ratio, " sphere pixels", sphere_px,
          "of", 8 / (math.pi * 0.01))
    assert abs(ratio - 1) < 0.02 and sphere_px > 0.3 * 8 / (math.pi * 0.01)
    # As a delta light (no radius) the image is noise-free.
    pt_scene.point_lights[next(iter(pt_scene.point_lights))].radius = 0.0
    img = reference_image(pt_scene, cam, spp=4, max_depth=2)
    assert np.abs(img - exp).mean() < 0.01 * exp.max()


def test_mirrored_instance_keeps_front_face():
    # A one-sided emitter facing +z, instanced with a mirror x -> -x: it must still emit toward +z.
    s = Scene("mirror")
    s.add_mesh(*quad((0, 0, 0), (0.5, 0, 0), (0, 0.5, 0)), albedo=0.0, emission=(1.0, 1.0, 1.0),
                     double_sided=False, transform=np.diag([-1.0, 1.0, 1.0, 1.0]))
    front, se = reference_irradiance(s, [[0, 0, 1.0]], [[0, 0, -1.0]], spp=4096, return_stderr=True)
    back = reference_irradiance(s, [[0, 0, -1.0]], [[0, 0, 1.0]], spp=256)
    # A Lambertian square of half-side b = 0.5 and radiance L = 1 seen on its axis from h = 1:
    # E = L int h^2 / d^4 dA = 4 L (b / r) atan(b / r), r = sqrt(b^2 + h^2)  (polygon-to-point form factor).
    x = 0.5 / math.sqrt(0.5 ** 2 + 1.0)
    expected = 4 * x * math.atan(x)
    print("square emitter on axis: E =", front[0, 0], "+-", se[0, 0], "expected", expected)
    assert abs(front[0, 0] - expected) < SIGMA * se[0, 0]
    assert np.all(back == 0.0)


def test_bad_input_is_a_clear_error():
    s = ground_scene(0.5)
    with pytest.raises(ValueError, match="points"):
        reference_irradiance(s, np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="normals"):
        reference_irradiance(s, np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="normals"):
        reference_irradiance(s, np.zeros((2, 3)), np.ones((3, 3)))
    with pytest.raises(ValueError, match="points"):
        reference_irradiance(s, [[0, np.nan, 0]], [[0, 1, 0]])
    with pytest.raises(ValueError, match="spp"):
        reference_irradiance(s, [[0, 1, 0]], [[0, 1, 0]], spp=0)
    with pytest.raises(ValueError, match="camera"):
        reference_image(s)
    with pytest.raises(TypeError, match="Scene"):
        to_mitsuba("not a scene")
    with pytest.raises(ValueError, match="max_depth"):
        to_mitsuba(s, max_depth=0)
    assert reference_irradiance(s, np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, 3)


def test_light_range_is_reported(recwarn):
    s = ground_scene(0.5)
    s.add_point_light((0, 1, 0), intensity=1.0, range=3.0)
    to_mitsuba(s)
    assert any("range" in str(w.message) for w in recwarn.list)
