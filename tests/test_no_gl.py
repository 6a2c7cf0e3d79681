"""No OpenGL (issue 17, "No-GL fallback"): where no context can be made, clipgi says so once, with the packages to
install, and renders the g-buffer on the CPU with Embree (clipgi.render.embree_renderer).

- In a fresh Python whose moderngl cannot make any context (a sitecustomize replaces moderngl's context
  constructors with ones that raise), with and without ``CLIPGI_NO_GL=1``: the message comes exactly once,
  ``Renderer()`` is the EmbreeRenderer, ``gi.update(camera)`` and ``gi.render`` run and stay finite, and
  ``clipgi render`` writes an image (``clipgi demo`` too, in the slow suite).
- The CPU renderer alone, against exact answers (no GL needed): positions, depths, normals, culling, cutouts,
  mirrored instances, sun shadows.
- Against the GL g-buffer on the same scene (needs GL): on the pixels both hit, away from depth edges, >= 98 % agree
  in position (1 mm), normal (1 deg), albedo (0.01) and object id, and the direct light agrees; the irradiance after
  K frames of GI from either g-buffer agrees within 1 % (mean) / 5 % (any point) with the same seed.

The module passes as a whole with GL disabled (``CLIPGI_NO_GL=1 pytest tests/test_no_gl.py``, a step of
.ci/run): the GL comparisons then use the test session's own EGL context where there is one and skip where not.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import clipgi
from clipgi.render import Renderer
from clipgi.render.embree_renderer import EmbreeRenderer
from clipgi.scenes.shapes import box, cylinder, rotate_y, scale, translate

SRC = Path(clipgi.__file__).resolve().parents[1]
# the message of clipgi.render.context.gl_context_or_none, and what it must name
FALLBACK_SAID = "clipgi: no OpenGL 3.3 context"
DISABLED_SAID = "clipgi: OpenGL off (CLIPGI_NO_GL="
FIX_NAMED = "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri"
ATTEMPT_SAID = "test: moderngl context creation attempted"
NO_GL_SITE = f"""
import sys
import moderngl

def _no_gl(*args, **kwargs):
    sys.stderr.write("{ATTEMPT_SAID}\\n")
    raise Exception("no OpenGL on this machine (tests/test_no_gl.py)")

moderngl.create_standalone_context = _no_gl
moderngl.create_context = _no_gl
"""
SMALL = {"voxel_resolution": (32, 16, 32), "probe_resolution": (16, 8, 16)}
# GL comparison tolerances (the acceptance text: >= 98 % of pixels agree, normals within 1 degree)
AGREE_FRACTION = 0.98
POSITION_TOL_M = 1e-3
NORMAL_TOL_DEG = 1.0
ALBEDO_TOL = 0.01
DIRECT_TOL = 0.02  # of the sun's irradiance: PCF shadow edges (GL) against one hard shadow ray (CPU)
EDGE_DEPTH_JUMP = 0.02  # a pixel whose 3x3 neighbourhood spans more than this relative depth is a depth edge


def _python(tmp_path: Path, code: str, *, disable_env: bool, args=(), env_extra=None,
            patch_moderngl: bool = True) -> subprocess.CompletedProcess:
    """Run ``code`` (or, with args, ``python -m clipgi.cli args``) in a fresh Python where moderngl cannot create a
    context (``patch_moderngl``), with this checkout's clipgi; ``disable_env``: with CLIPGI_NO_GL=1 too."""
    env = dict(os.environ)
    path = [str(SRC), env.get("PYTHONPATH", "")]
    if patch_moderngl:
        site = tmp_path / "no_gl_site"
        site.mkdir(exist_ok=True)
        (site / "sitecustomize.py").write_text(NO_GL_SITE)
        path.insert(0, str(site))
    env["PYTHONPATH"] = os.pathsep.join(path)
    env["CLIPGI_QUIET"] = "1"
    env.pop("CLIPGI_NO_GL", None)
    if disable_env:
        env["CLIPGI_NO_GL"] = "1"
    env.update(env_extra or {})
    cmd = [sys.executable, "-m", "clipgi.cli", *args] if args else [sys.executable, "-c", textwrap.dedent(code)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path, check=False)


GI_SCRIPT = """
    import json
    import numpy as np
    import clipgi
    from clipgi.scenes.shapes import box

    s = clipgi.Scene("yard")
    g = box((-8, -1, -8), (8, 0, 8)); s.add_mesh(g.vertices, g.faces, albedo=0.5, normals=g.normals)
    b = box((-1, 0, -1), (1, 2, 1)); s.add_mesh(b.vertices, b.faces, albedo=(0.8, 0.3, 0.2))
    s.sun = clipgi.Sun.from_angles(40, 30, 3.0); s.sky = clipgi.UniformSky(0.5)
    cam = clipgi.Camera((5, 2.5, 6), (0, 0.5, 0), width=160, height=90)
    kinds = [type(clipgi.Renderer()).__name__, type(clipgi.Renderer()).__name__]
    gi = clipgi.GI(s, "low", voxel_resolution=(32, 16, 32), probe_resolution=(16, 8, 16),
                   gbuffer_size=(160, 90))
    stats = [gi.update(cam).feedback_samples for _ in range(2)]
    e = gi.irradiance(np.array([[3.0, 0.01, 3.0]]), np.array([[0.0, 1.0, 0.0]]))
    image = gi.render(cam)
    gpu_image = gi.render(cam, pipeline="gpu")  # the GPU pipeline falls back to NumPy composition
    print(json.dumps({"renderers": kinds, "gi_renderer": type(gi.renderer).__name__, "feedback": stats,
                      "irradiance": e.tolist(), "finite": bool(np.isfinite(image).all()),
                      "lit": float(image.mean()), "same": bool(np.allclose(image, gpu_image))}))
"""


def _check_gi_run(r: subprocess.CompletedProcess) -> dict:
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    print(out)
    assert out["renderers"] == ["EmbreeRenderer", "EmbreeRenderer"]
    assert out["gi_renderer"] == "EmbreeRenderer"
    assert all(n > 0 for n in out["feedback"])  # the feedback read the CPU g-buffer's pixels
    e = np.asarray(out["irradiance"])
    # open ground, uniform sky L = 0.5: E_up -> pi L (loose: 2 frames at 16^3 probes)
    assert np.all(np.isfinite(e)) and np.all(np.abs(e / (math.pi * 0.5) - 1) < 0.25)
    assert out["finite"] and out["lit"] > 0 and out["same"]
    return out


def test_without_gl_clipgi_says_so_once_with_the_fix_and_the_gi_runs(tmp_path):
    """No context can be made: one message naming the packages, two renderers and a GI all on the CPU, moderngl
    tried once only (the failure is remembered)."""
    r = _python(tmp_path, GI_SCRIPT, disable_env=False)
    print(r.stderr[-2000:])
    _check_gi_run(r)
    assert r.stderr.count(FALLBACK_SAID) == 1
    assert FIX_NAMED in r.stderr and "CLIPGI_NO_GL=1" in r.stderr
    assert r.stderr.count(ATTEMPT_SAID) == 1


def test_clipgi_no_gl_env_chooses_the_cpu_without_trying_opengl(tmp_path):
    r = _python(tmp_path, GI_SCRIPT, disable_env=True)
    print(r.stderr[-2000:])
    _check_gi_run(r)
    assert r.stderr.count(DISABLED_SAID) == 1
    assert FALLBACK_SAID not in r.stderr
    assert ATTEMPT_SAID not in r.stderr


def test_an_egl_without_any_driver_falls_back(tmp_path):
    """The real failure, moderngl untouched: libglvnd's EGL pointed at no vendor library (what a machine without
    Mesa or a GPU driver has) raises in moderngl, and clipgi falls back with its one message."""
    code = """
        import numpy as np
        import clipgi
        from clipgi.scenes.shapes import box
        s = clipgi.Scene("one box")
        b = box((-1, -1, -1), (1, 1, 1)); s.add_mesh(b.vertices, b.faces)
        r = clipgi.Renderer()
        gb = r.render_gbuffer(s, clipgi.Camera((0, 0, 4), (0, 0, 0), width=32, height=32))
        print(type(r).__name__, int(gb.mask.sum()), float(np.nanmax(gb.depth[gb.mask])))
    """
    r = _python(tmp_path, code, disable_env=False, patch_moderngl=False,
                env_extra={"__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "no-such-vendor.json"),
                           "CLIPGI_HEADLESS": "1"})
    print(r.stdout, r.stderr[-2000:])
    assert r.returncode == 0, r.stderr[-3000:]
    kind, hits, far = r.stdout.split()
    assert kind == "EmbreeRenderer" and int(hits) > 100 and 2.9 < float(far) < 4.0
    assert r.stderr.count(FALLBACK_SAID) == 1 and FIX_NAMED in r.stderr


def _write_obj(path: Path) -> Path:
    parts = [box((-6, -1, -6), (6, 0, 6)), box((-1, 0, -1), (1, 2, 1))]
    lines, off = [], 1
    for p in parts:
        lines += [f"v {x} {y} {z}" for x, y, z in p.vertices]
        lines += [f"f {a + off} {b + off} {c + off}" for a, b, c in p.faces]
        off += len(p.vertices)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_clipgi_render_without_gl_writes_an_image(tmp_path):
    from PIL import Image

    scene = _write_obj(tmp_path / "yard.obj")
    out = tmp_path / "yard.png"
    r = _python(tmp_path, "", disable_env=False,
                args=("render", str(scene), "--camera", "5,3,6,0,0.5,0", "--size", "160x90", "-o", str(out)))
    print(r.stdout, r.stderr[-2000:])
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count(FALLBACK_SAID) == 1
    rgb = np.asarray(Image.open(out).convert("RGB"), np.float32)
    assert rgb.shape == (90, 160, 3)
    # the default sun: the lit ground is brighter than the box's shadow on it, and the sky is not black
    assert rgb.mean() > 40 and rgb.std() > 10


@pytest.mark.slow
def test_clipgi_demo_without_gl(tmp_path):
    from PIL import Image

    out = tmp_path / "demo.png"
    r = _python(tmp_path, "", disable_env=True,
                args=("demo", "--size", "160x90", "--frames", "2", "--quality", "low", "-o", str(out)))
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stderr.count(DISABLED_SAID) == 1
    rgb = np.asarray(Image.open(out).convert("RGB"), np.float32)
    assert rgb.shape == (90, 160, 3) and rgb.std() > 10


# -- the CPU renderer against exact answers (no GL) ------------------------------------------------------------
def test_cpu_gbuffer_exact_on_a_plane_a_cutout_a_culled_face_and_a_mirrored_instance():
    s = clipgi.Scene("exact")
    g = box((-10, -1, -10), (10, 0, 10))
    ground_id = s.add_mesh(g.vertices, g.faces, albedo=0.5, normals=g.normals)
    q = np.array([[-1, 0.5, 2], [1, 0.5, 2], [1, 1.5, 2], [-1, 1.5, 2]], np.float32)  # front faces +z
    alpha = np.repeat([[0.0], [1.0], [0.0], [1.0]], 8, axis=1)[..., None]  # rows from the image top
    tex = clipgi.Texture(np.concatenate([np.ones((4, 8, 3)), alpha], 2))
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    # v = 0 is the image bottom: v in [0, 0.25) and [0.5, 0.75) are kept, the rest cut out
    quad_id = s.add_mesh(q, [[0, 1, 2], [0, 2, 3]], albedo=(0.2, 0.4, 0.6), uvs=uv, texture=tex, alpha_cutoff=0.5)
    # in front of it, facing away from the camera (its back is seen: culled)
    culled_id = s.add_mesh(q + np.float32([0, 0, 1]), [[0, 2, 1], [0, 3, 2]], albedo=0.9, double_sided=False)
    # a single-sided roof facing up, seen from below (culled for the camera) but casting the sun's shadow
    roof = np.array([[1.2, 2.5, 0.5], [2.0, 2.5, 0.5], [2.0, 2.5, -1.0], [1.2, 2.5, -1.0]], np.float32)
    roof_id = s.add_mesh(roof, [[0, 1, 2], [0, 2, 3]], albedo=0.9, double_sided=False)
    b = box((0, 0, 0), (1, 1, 1))
    bid = s.add_mesh(b.vertices, b.faces, albedo=(0.9, 0.1, 0.1), normals=b.normals, transform=translate((4, 0, -4)))
    mirrored_id = s.add_instance(bid, translate((-4, 0, -4)) @ scale((-1.0, 1.0, 1.0)))  # x in [-5, -4]
    s.sun = clipgi.Sun.from_angles(90.0 - 1e-3, 0.0, 2.0)
    r = EmbreeRenderer()
    cam = clipgi.Camera((0, 1, 6), (0, 1, 0), width=64, height=64, fov_deg=40)
    gb = r.render_gbuffer(s, cam)
    assert culled_id not in gb.object_id and roof_id not in gb.object_id
    col = gb.shape[1] // 2
    on_quad = np.flatnonzero(gb.object_id[:, col] == quad_id)
    assert len(on_quad) > 5
    p = gb.position[on_quad, col]
    np.testing.assert_allclose(p[:, 2], 2.0, atol=1e-5)
    v = p[:, 1] - 0.5  # the quad's v coordinate
    pixel = 0.05  # m: a pixel's footprint there (4 m at 40 deg / 64 px), the tolerance at the cut edges
    assert np.all((v < 0.25 + pixel) | ((v > 0.5 - pixel) & (v < 0.75 + pixel)))
    assert np.any(v < 0.2) and np.any((v > 0.55) & (v < 0.7))
    np.testing.assert_allclose(gb.normal[on_quad, col], np.tile([0, 0, 1], (len(on_quad), 1)), atol=1e-6)
    np.testing.assert_allclose(gb.depth[on_quad, col], 4.0, atol=1e-5)
    np.testing.assert_allclose(gb.albedo[on_quad, col], np.tile([0.2, 0.4, 0.6], (len(on_quad), 1)), atol=1e-6)
    # ground pixels: on y = 0, normal up, depth = dot(p - eye, forward), the overhead sun: E = 2 n.l where lit
    ground = gb.object_id == ground_id
    gp = gb.position[ground]
    np.testing.assert_allclose(gp[:, 1], 0.0, atol=1e-5)
    np.testing.assert_allclose(gb.depth[ground], (gp - cam.position) @ cam.forward, rtol=1e-5)
    np.testing.assert_allclose(gb.normal[ground], np.tile([0, 1, 0], (len(gp), 1)), atol=1e-6)
    lit = gb.sun_visibility[ground] > 0.5
    np.testing.assert_allclose(gb.direct_irradiance[ground][lit], 2.0, rtol=1e-4)
    x, z = gb.position[..., 0], gb.position[..., 2]
    under = ground & (x > 1.3) & (x < 1.9) & (z > -0.9) & (z < 0.4)
    beside = ground & (x > 2.1) & (np.abs(z) < 0.4)
    assert np.any(under) and np.any(beside)
    assert np.all(gb.sun_visibility[under] == 0.0) and np.all(gb.direct_irradiance[under] == 0.0)
    assert np.all(gb.sun_visibility[beside] == 1.0)
    # the mirrored box: outward, axis-aligned normals, toward the viewer (a mirror must not turn them inside out)
    cam2 = clipgi.Camera((-4.5, 3, 0), (-4.5, 0.5, -3.5), width=48, height=48)
    gb2 = r.render_gbuffer(s, cam2)
    m = gb2.object_id == mirrored_id
    n = gb2.normal[m]
    assert m.sum() > 50
    assert np.all((n * (cam2.position - gb2.position[m])).sum(axis=1) > 0)
    assert np.all(np.isclose(np.abs(n).max(axis=1), 1.0, atol=1e-5))


def test_cpu_renderer_follows_scene_edits_and_materials():
    s = clipgi.Scene("edits")
    g = box((-5, -1, -5), (5, 0, 5))
    gid = s.add_mesh(g.vertices, g.faces, albedo=0.5)
    r = EmbreeRenderer()
    cam = clipgi.Camera((0, 4, 4), (0, 0, 0), width=32, height=32)
    a = r.render_gbuffer(s, cam)
    s.meshes[gid].material = clipgi.Material(base_color=(0.1, 0.2, 0.3))  # replaced in place: no revision bump
    b = r.render_gbuffer(s, cam)
    assert r.cpu_scene(s).builds == 1
    np.testing.assert_allclose(b.albedo[b.mask], np.tile([0.1, 0.2, 0.3], (int(b.mask.sum()), 1)), atol=1e-6)
    c = box((-1, 0, -1), (1, 1, 1))
    s.add_mesh(c.vertices, c.faces, albedo=0.9)
    d = r.render_gbuffer(s, cam)
    assert r.cpu_scene(s).builds == 2
    assert np.sum(d.depth < a.depth - 0.5) > 20  # the new box is in front of the ground


# -- against the GL g-buffer ---------------------------------------------------------------------------------------
def _uv_sphere(radius: float, n: int = 24):
    th, ph = np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n + 1)
    t, p = np.meshgrid(th, ph, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) * (2 * n + 1)).reshape(n + 1, 2 * n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)])
    return (v * radius).astype(np.float32), f.astype(np.int32), v.astype(np.float32)


def _smooth_texture(n: int = 32):
    """A low-frequency colour field (the CPU's mip level choice differs from llvmpipe's a little: a smooth texture
    keeps that out of the comparison; README "No OpenGL" gives a hard checker's figure)."""
    y, x = np.meshgrid(np.arange(n) / n, np.arange(n) / n, indexing="ij")
    rgb = np.stack([0.5 + 0.4 * np.sin(2 * np.pi * x), 0.5 + 0.4 * np.cos(2 * np.pi * y), 0.3 + 0.2 * x], -1)
    alpha = (0.5 + 0.5 * np.sin(2 * np.pi * y))[..., None]
    return clipgi.Texture(np.concatenate([rgb, alpha], -1).astype(np.float32))


def comparison_scene():
    """Smooth and faceted meshes, instances (one mirrored), a textured floor patch, an alpha-cut quad, a
    single-sided quad, an emitter, a heightmap with a colour map, sun, sky, a point and a spot light."""
    s = clipgi.Scene("no-GL comparison")
    g = box((-6, -1, -6), (6, 0, 6))
    s.add_mesh(g.vertices, g.faces, albedo=0.5, normals=g.normals)
    b = box((-1, 0, -1), (1, 2, 1))
    bid = s.add_mesh(b.vertices, b.faces, albedo=(0.8, 0.2, 0.2))  # no normals: faceted
    s.add_instance(bid, translate((3.0, 0, -2)) @ rotate_y(30))
    s.add_instance(bid, translate((-3.0, 0, -2)) @ scale((-1.0, 0.5, 1.0)))
    v, f, n = _uv_sphere(0.8)
    s.add_mesh(v, f, albedo=(0.2, 0.6, 0.9), normals=n, transform=translate((1.5, 0.8, 2.0)), metalness=0.25,
               roughness=0.3)
    tex = _smooth_texture()
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    q = np.array([[-3, 0, 1], [-1, 0, 1], [-1, 2, 1], [-3, 2, 1]], np.float32)
    s.add_mesh(q, [[0, 1, 2], [0, 2, 3]], albedo=1.0, uvs=uv, texture=tex, alpha_cutoff=0.5, name="cutout")
    floor = np.array([[2, 0.02, 3.5], [5, 0.02, 3.5], [5, 0.02, 0.5], [2, 0.02, 0.5]], np.float32)
    s.add_mesh(floor, [[0, 1, 2], [0, 2, 3]], albedo=1.0, uvs=uv, texture=tex, name="textured floor")
    wall = np.array([[-5, 0, -4], [-5, 1.5, -4], [-5, 1.5, -1], [-5, 0, -1]], np.float32)
    s.add_mesh(wall, [[0, 1, 2], [0, 2, 3]], albedo=0.7, double_sided=False, name="single-sided")
    c = cylinder(0.3, 1.5, 12)
    s.add_mesh(c.vertices, c.faces, albedo=0.6, normals=c.normals, emission=(0.5, 0.4, 0.1),
               transform=translate((-1.5, 0, 3.5)), name="emitter")
    hz, hx = np.meshgrid(np.linspace(0, 1, 17), np.linspace(0, 1, 17), indexing="ij")
    s.add_heightmap(0.3 * np.sin(3 * hx) * np.cos(2 * hz) + 0.05, cell_size=0.25, origin=(-5.5, 2.0),
                    albedo=(0.6, 0.8, 0.5), color_map=_smooth_texture(16))
    s.sun = clipgi.Sun.from_angles(35, 40, 3.0)
    s.sky = clipgi.UniformSky(0.4)
    s.add_point_light((0, 3, 2), (6, 5, 4), range=8.0)
    s.add_spot_light((-2, 3, -4), (0.3, -1, 0.4), (8, 8, 10), 20, 35)
    return s


COMPARE_CAMERAS = [clipgi.Camera((7, 4.5, 8), (0, 0.5, 0), width=320, height=180),
                   clipgi.Camera((-6, 2.5, 5), (0, 0.5, -1), width=320, height=180)]


def _interior(gb) -> np.ndarray:
    """Hit pixels whose 3x3 neighbourhood is all surface of one object at nearly one depth (no depth edge)."""
    h, w = gb.shape
    d = np.where(gb.mask, gb.depth, -1.0)  # the background: never within the jump of a surface's depth
    pad = np.pad(d, 1, mode="edge")
    ids = np.pad(gb.object_id, 1, mode="edge")
    ok = gb.mask.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            nd = pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            ni = ids[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
            ok &= (np.abs(nd - d) <= EDGE_DEPTH_JUMP * d) & (ni == gb.object_id)
    return ok


@pytest.mark.gl
@pytest.mark.parametrize("view", range(len(COMPARE_CAMERAS)))
def test_cpu_gbuffer_matches_the_gl_gbuffer(gl_context, view):
    s = comparison_scene()
    cam = COMPARE_CAMERAS[view]
    a = Renderer(gl_context, terrain_lod=False).render_gbuffer(s, cam)  # the whole terrain grid, as the CPU
    c = EmbreeRenderer().render_gbuffer(s, cam)
    mask_agree = float((a.mask == c.mask).mean())
    px = _interior(a) & c.mask
    n_px = int(px.sum())
    pos = np.linalg.norm(a.position - c.position, axis=-1)[px] <= POSITION_TOL_M
    ang = np.degrees(np.arccos(np.clip((a.normal * c.normal).sum(-1), -1, 1)))[px] <= NORMAL_TOL_DEG
    alb = np.abs(a.albedo - c.albedo).max(-1)[px] <= ALBEDO_TOL
    oid = (a.object_id == c.object_id)[px]
    emi = np.abs(a.emission - c.emission).max(-1)[px] <= 1e-6
    direct = np.abs(a.direct_irradiance - c.direct_irradiance).max(-1)[px] <= DIRECT_TOL * 3.0
    every = pos & ang & alb & oid & emi
    print(f"view {view}: {n_px} interior pixels; mask agrees on {mask_agree:.4%} of all; position {pos.mean():.4%}, "
          f"normal {ang.mean():.4%}, albedo {alb.mean():.4%}, object id {oid.mean():.4%}, all at once "
          f"{every.mean():.4%}, direct light {direct.mean():.4%}")
    assert n_px > 0.2 * cam.width * cam.height
    assert mask_agree >= 0.995
    assert every.mean() >= AGREE_FRACTION
    assert direct.mean() >= 0.97  # hard shadow-ray edges against GL's filtered shadow maps
    np.testing.assert_allclose(a.roughness[px], c.roughness[px], atol=1e-6)
    np.testing.assert_allclose(a.metalness[px], c.metalness[px], atol=1e-6)


def _gi_scene():
    s = clipgi.Scene("yard")
    g = box((-30, -1, -30), (30, 0, 30))
    s.add_mesh(g.vertices, g.faces, albedo=0.5, normals=g.normals)
    for x, z, c in [(-2, -3, (0.8, 0.3, 0.2)), (3, -1, (0.3, 0.7, 0.3)), (0, 3, (0.7, 0.7, 0.7))]:
        b = box((x - 1, 0, z - 1), (x + 1, 2.5, z + 1))
        s.add_mesh(b.vertices, b.faces, albedo=c, normals=b.normals)
    s.sun = clipgi.Sun.from_angles(35, 40, 3.0)
    s.sky = clipgi.UniformSky(0.5)
    return s


@pytest.mark.gl
def test_irradiance_after_k_frames_matches_the_gl_path(gl_context):
    """The same seed, K frames of GI from each renderer's g-buffer (the feedback reads them): irradiance at ground and
    wall points within 1 % on average and 5 % at every point (measured: 3e-5 at most)."""
    k = 6
    cam = clipgi.Camera((8, 3, 9), (0, 1, 0))
    pts = np.array([[-4.0, 0.02, 1.0], [1.5, 0.02, -3.0], [4.5, 0.02, 2.0], [-3.05, 1.2, -3.0], [4.05, 1.2, -1.0],
                    [0.0, 1.2, 4.05]])
    nrm = np.array([[0, 1, 0], [0, 1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0], [0, 0, 1]], float)
    out = []
    for renderer in (Renderer(gl_context), EmbreeRenderer()):
        gi = clipgi.GI(_gi_scene(), "low", seed=3, renderer=renderer, **SMALL)
        for _ in range(k):
            gi.update(cam)
        out.append(gi.irradiance(pts, nrm))
    gl, cpu = out
    rel = np.abs(cpu - gl).mean(axis=1) / gl.mean(axis=1)
    print(f"irradiance after {k} frames, CPU vs GL g-buffer: mean {rel.mean():.2e}, max {rel.max():.2e}")
    assert np.all(np.isfinite(cpu)) and np.all(gl > 0)
    assert rel.mean() <= 0.01
    assert rel.max() <= 0.05
