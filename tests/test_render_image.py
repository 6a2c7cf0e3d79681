"""NumPy side of the renderer: shade(), tone mapping, image files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clipgi import Camera, EnvironmentSky, GBuffer, Texture, UniformSky
from clipgi.render import read_image, shade, tonemap, write_image
from clipgi.render.tonemap import aces_filmic, auto_exposure
from clipgi.scene.texture import linear_to_srgb


def make_gbuffer(h=4, w=6, background_cols=2, camera=None):
    rng = np.random.default_rng(0)
    oid = np.zeros((h, w), np.int32)
    oid[:, :background_cols] = -1
    return GBuffer(position=rng.normal(size=(h, w, 3)), normal=np.broadcast_to([0, 1, 0], (h, w, 3)),
                   albedo=rng.uniform(0, 1, (h, w, 3)), emission=rng.uniform(0, 2, (h, w, 3)),
                   object_id=oid, direct_irradiance=rng.uniform(0, 5, (h, w, 3)), camera=camera)


def test_shade_is_albedo_over_pi_times_irradiance_plus_emission():
    gb = make_gbuffer()
    e = np.random.default_rng(1).uniform(0, 3, gb.shape + (3,)).astype(np.float32)
    out = shade(gb, e, sky=UniformSky((0.2, 0.3, 0.4)))
    m = gb.mask
    want = gb.albedo / math.pi * (gb.direct_irradiance + e) + gb.emission
    np.testing.assert_allclose(out[m], want[m], rtol=1e-6)
    np.testing.assert_allclose(out[~m], np.broadcast_to([0.2, 0.3, 0.4], ((~m).sum(), 3)))
    assert out.dtype == np.float32 and out.shape == gb.shape + (3,)


def test_shade_ambient_fallback_is_pi_mean_sky_radiance():
    gb = make_gbuffer()
    sky = UniformSky((0.5, 0.25, 1.0))
    out = shade(gb, None, sky)
    m = gb.mask
    want = gb.albedo / math.pi * (gb.direct_irradiance + math.pi * np.array([0.5, 0.25, 1.0])) + gb.emission
    np.testing.assert_allclose(out[m], want[m], rtol=1e-6)
    # no sky: no ambient, black background
    out0 = shade(gb, None, None)
    np.testing.assert_allclose(out0[m], (gb.albedo / math.pi * gb.direct_irradiance + gb.emission)[m], rtol=1e-6)
    assert np.all(out0[~m] == 0)


def test_shade_environment_background_follows_view_direction():
    cam = Camera((0, 0, 0), (0, 0, -1), width=8, height=6, fov_deg=90)
    tex = np.zeros((8, 16, 3), np.float32)
    tex[:4] = (1.0, 0.0, 0.0)  # upper hemisphere red
    tex[4:] = (0.0, 0.0, 1.0)  # lower blue
    sky = EnvironmentSky(Texture(tex))
    gb = make_gbuffer(6, 8, background_cols=8, camera=cam)
    out = shade(gb, None, sky)
    assert np.all(out[:3, :, 0] == 1) and np.all(out[3:, :, 2] == 1)  # top rows look up, bottom rows down
    gb.camera = None
    with pytest.raises(ValueError, match="camera"):
        shade(gb, None, sky)


def test_shade_rejects_bad_input():
    gb = make_gbuffer()
    with pytest.raises(ValueError, match="indirect_irradiance"):
        shade(gb, np.zeros((2, 2, 3)))
    bad = np.zeros(gb.shape + (3,), np.float32)
    bad[0, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        shade(gb, bad)
    with pytest.raises(ValueError, match="GBuffer"):
        shade(np.zeros((2, 2, 3)))


# ------------------------------------------------------------------------------------ tonemap ----
def test_tonemap_monotonic_black_and_mid_grey():
    x = np.linspace(0, 50, 2001, dtype=np.float32)
    y = aces_filmic(x)
    assert y[0] == 0 and np.all(np.diff(y) >= 0) and y[-1] <= 1
    img = np.broadcast_to(x[None, :, None], (1, x.size, 3))
    out = tonemap(img, exposure=0.0)
    assert out.dtype == np.uint8 and np.all(np.diff(out[0, :, 0].astype(int)) >= 0)
    assert out[0, 0, 0] == 0 and out[0, -1, 0] == 255
    # mid grey 0.18 at exposure 0: ACES(0.18) = 0.0867 / 0.3249 = 0.2669 -> sRGB 0.5535 -> 141
    grey = tonemap(np.full((2, 2, 3), 0.18, np.float32), exposure=0.0)
    want = 0.18 * (2.51 * 0.18 + 0.03) / (0.18 * (2.43 * 0.18 + 0.59) + 0.14)
    assert want == pytest.approx(0.2669, abs=1e-4)
    assert np.all(grey == round(float(linear_to_srgb(np.float32(want))) * 255)) and np.all(grey == 141)
    # one stop up doubles the input
    np.testing.assert_array_equal(tonemap(np.full((1, 1, 3), 0.09, np.float32), exposure=1.0), grey[:1, :1])


def test_auto_exposure_keys_geometric_mean_to_mid_grey_and_ignores_background():
    rng = np.random.default_rng(2)
    img = rng.uniform(0.5, 2.0, (16, 16, 3)).astype(np.float32)
    a = tonemap(img)
    b = tonemap(img * 37.0)
    np.testing.assert_array_equal(a, b)  # auto exposure makes the absolute scale irrelevant
    y = img @ np.array([0.2126, 0.7152, 0.0722], np.float32)
    assert auto_exposure(img) == pytest.approx(math.log2(0.18 / math.exp(np.log(y).mean())), abs=1e-5)
    # a bright background outside the mask does not change the exposure of the masked pixels
    mask = np.zeros((16, 16), bool)
    mask[:, :8] = True
    img2 = img.copy()
    img2[:, 8:] = 1e4
    assert auto_exposure(img2, mask) == pytest.approx(auto_exposure(img[:, :8]), abs=1e-6)


def test_tonemap_robust_to_black_and_nonfinite():
    assert np.all(tonemap(np.zeros((4, 4, 3), np.float32)) == 0)
    img = np.full((2, 2, 3), 0.5, np.float32)
    img[0, 0] = np.nan
    img[0, 1] = np.inf
    out = tonemap(img)
    assert np.all(out[0, :2] == 0) and np.all(out[1] > 0)
    with pytest.raises(ValueError, match="radiance"):
        tonemap(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="exposure"):
        tonemap(img, exposure=float("nan"))


# --------------------------------------------------------------------------------------- files ----
def test_png_and_exr_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    img = rng.uniform(0, 4, (9, 13, 3)).astype(np.float32)
    write_image(tmp_path / "a.png", img, exposure=-1.0)
    png = read_image(tmp_path / "a.png")
    assert png.dtype == np.uint8 and png.shape == (9, 13, 3)
    np.testing.assert_array_equal(png, tonemap(img, exposure=-1.0))
    write_image(tmp_path / "a.exr", img)
    exr = read_image(tmp_path / "a.exr")
    assert exr.dtype == np.float32
    np.testing.assert_array_equal(exr, img)


def test_bad_extension_and_missing_file(tmp_path):
    img = np.zeros((2, 2, 3), np.float32)
    with pytest.raises(ValueError, match=r"\.png, \.exr"):
        write_image(tmp_path / "a.jpg", img)
    with pytest.raises(ValueError, match="supported"):
        read_image(tmp_path / "a.tiff")
    with pytest.raises(FileNotFoundError):
        read_image(tmp_path / "none.png")
    with pytest.raises(ValueError, match="radiance"):
        write_image(tmp_path / "a.png", np.zeros((2, 2)))
