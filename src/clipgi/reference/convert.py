"""clipgi Scene -> Mitsuba 3 scene dictionary (for ``mi.load_dict``).

Conventions bridged here (each one is checked by tests/test_reference.py):

- Geometry: every DrawItem (mesh at ``world_from_object``) and every heightmap becomes an ``mi.Mesh`` built
  from arrays, already in world space (positions p_w = M p_o; normals n_w = normalize(M^-T n_o)). A
  transform with det < 0 mirrors the mesh, so the winding is reversed to keep counter-clockwise = front.
- UVs: clipgi has v = 0 at the *bottom* of the image (row H-1); Mitsuba's bitmap has v = 0 at the top
  (row 0), so v_mitsuba = 1 - v_clipgi.
- Materials (``diffuse_only``): "diffuse" with reflectance = base_color x texture x (1 - metalness), the
  texture as a linear bitmap (raw=True); double-sided materials are wrapped in "twosided"; alpha cutoff /
  opacity in "mask". Emission -> an "area" emitter with that radiance. Like Mitsuba's and pbrt's area
  lights it emits from the FRONT face only (the side counter-clockwise winding faces).
- Sun -> "directional" (Mitsuba's direction is where light travels: -sun.direction), irradiance E.
- HosekWilkieSky (sun above the horizon) -> Mitsuba's own "sunsky" with the same sun_direction, turbidity and
  albedo, sun_scale 0 (clipgi's Sun is the "directional" above) and sky_scale = 106.75 (clipgi's units are
  Mitsuba's per-nm radiance times the CIE y-bar integral); its local frame is Z up, so to_world takes local
  (x, y, z) to world (z, x, y). With the sun below the horizon Mitsuba's sky is black: clipgi's twilight sky
  is handed over as an "envmap" sampled from radiance_in.
- UniformSky -> "constant" radiance L. EnvironmentSky -> "envmap" from the array. clipgi maps a world
  direction d to e = R^T d, u = atan2(e_x, -e_z)/(2 pi) + 1/2, v = acos(e_y)/pi; Mitsuba maps its local
  direction l = T^-1 d to u = atan2(l_x, -l_z)/(2 pi), v = acos(l_y)/pi. The extra half turn is a rotation
  by pi about Y: l = diag(-1, 1, -1) e, so T = R diag(-1, 1, -1).
- PointLight -> "point" intensity I (W/sr); with ``point_light_spheres`` and radius > 0 a sphere area light
  of radiance L = I / (pi r^2) (a uniformly bright sphere has intensity L pi r^2 in every direction).
- SpotLight -> "spot": intensity I, cutoff_angle = outer angle. clipgi's falloff is a smoothstep in cos
  between the inner and outer angles; Mitsuba's own is linear in angle, so (for outer < 90 deg) the falloff
  is baked into the spot's projected texture and Mitsuba's own ramp is squeezed to nothing.
- Camera -> "perspective": fov_axis "y", fov = fov_deg; Mitsuba's camera space is +x LEFT, +y up, +z
  forward (its look_at), so to_world has columns (-right, up, forward, position); the image is then not
  mirrored relative to Camera.pixel_directions() (row 0 = top, column 0 = left).
- A point light's or spot's ``range`` has no physical counterpart; it is ignored, with a warning.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from ..scene import Camera, EnvironmentSky, HosekWilkieSky, Material, Scene, UniformSky
from ..scene.sunsky import CIE_Y_INTEGRAL_NM
from .variant import activate

# Mitsuba's texture v runs top-down, clipgi's bottom-up.
FLIP_V = True
# Resolution of the baked spot-light falloff texture (texels per side).
SPOT_FALLOFF_TEXELS = 256
# Mitsuba's linear spot ramp is squeezed into this many degrees just inside the cutoff.
SPOT_RAMP_DEG = 1e-3
# Beyond this outer angle the projected-texture trick (tan(outer)) breaks down: Mitsuba's linear ramp is used.
SPOT_TEXTURE_MAX_OUTER_DEG = 89.0
# Rotation by pi about Y between clipgi's lat-long u origin and Mitsuba's.
ENV_HALF_TURN = np.diag([-1.0, 1.0, -1.0])
# Environment maps with fewer rows than this are resampled finer (see ``envmap_pixels``).
ENV_MIN_ROWS = 256
# Mitsuba's sunsky is Z up: local (x, y, z) -> clipgi world (z, x, y) (a rotation).
SUNSKY_TO_WORLD = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], np.float64)
# Lat-long resolution of a twilight HosekWilkieSky handed to Mitsuba as an envmap.
TWILIGHT_ENV_SIZE = (512, 256)


def _rgb(value) -> dict:
    return {"type": "rgb", "value": [float(c) for c in np.asarray(value, np.float64).reshape(3)]}


def _bitmap(mi, pixels: np.ndarray, *, filter_type: str = "bilinear") -> dict:
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(pixels, np.float32)), "raw": True,
            "filter_type": filter_type, "wrap_mode": "repeat"}


def _reflectance(mi, material: Material, diffuse_only: bool):
    """Mitsuba texture dict of the (diffuse) reflectance: base colour x texture (x (1 - metalness))."""
    factor = np.asarray(material.base_color, np.float32)
    if diffuse_only:
        factor = factor * (1.0 - material.metalness)
    tex = material.base_color_texture
    if tex is None:
        return _rgb(factor)
    # Reflectance is clipped to [0, 1]: a linear texel above 1 would create energy.
    pixels = np.clip(tex.rgba[:, :, :3] * factor, 0.0, 1.0)
    return _bitmap(mi, pixels)


def material_bsdf(mi, material: Material, diffuse_only: bool = True) -> dict:
    """The Mitsuba BSDF dict for a clipgi Material."""
    if diffuse_only:
        bsdf = {"type": "diffuse", "reflectance": _reflectance(mi, material, True)}
    else:
        bsdf = {"type": "principled", "base_color": _reflectance(mi, material, False),
                "roughness": float(material.roughness), "metallic": float(material.metalness)}
    if material.double_sided:
        bsdf = {"type": "twosided", "bsdf": bsdf}
    tex = material.base_color_texture
    if material.alpha_cutoff is not None and tex is not None and tex.pixels.shape[2] == 4:
        coverage = (tex.pixels[:, :, 3:4] >= material.alpha_cutoff).astype(np.float32)
        bsdf = {"type": "mask", "opacity": _bitmap(mi, coverage, filter_type="nearest"), "bsdf": bsdf}
    elif material.opacity < 1.0:
        bsdf = {"type": "mask", "opacity": {"type": "spectrum", "value": float(material.opacity)}, "bsdf": bsdf}
    return bsdf


def _world_mesh_arrays(vertices, faces, normals, world_from_object):
    """Positions, faces (winding kept front-facing) and normals in world space."""
    m = np.asarray(world_from_object, np.float64)
    lin = m[:3, :3]
    p = (vertices.astype(np.float64) @ lin.T + m[:3, 3]).astype(np.float32)
    f = faces.astype(np.uint32)
    if np.linalg.det(lin) < 0:  # a mirror flips counter-clockwise into clockwise
        f = f[:, [0, 2, 1]]
    n = None
    if normals is not None:
        nw = normals.astype(np.float64) @ np.linalg.inv(lin)  # (M^-T n)^T = n^T M^-1
        ln = np.linalg.norm(nw, axis=1, keepdims=True)
        n = (nw / np.where(ln > 0, ln, 1.0)).astype(np.float32)
    return np.ascontiguousarray(p), np.ascontiguousarray(f), n


def make_mesh(mi, name: str, vertices, faces, *, normals=None, uvs=None, bsdf: dict, emission=None):
    """An ``mi.Mesh`` from world-space arrays, with its BSDF (and area emitter when ``emission`` > 0)."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(bsdf)
    if emission is not None and max(emission) > 0.0:
        props["emitter"] = mi.load_dict({"type": "area", "radiance": _rgb(emission)})
    mesh = mi.Mesh(name, len(vertices), len(faces), props=props, has_vertex_normals=normals is not None,
                   has_vertex_texcoords=uvs is not None)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).ravel())
    params["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).ravel())
    if normals is not None:
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).ravel())
    if uvs is not None:
        uv = np.array(uvs, np.float32)
        if FLIP_V:
            uv[:, 1] = 1.0 - uv[:, 1]
        params["vertex_texcoords"] = mi.Float(uv.ravel())
    params.update()
    return mesh


def sensor_to_world(camera: Camera) -> np.ndarray:
    """Mitsuba camera-to-world matrix: columns (-right, true_up, forward, position)."""
    m = np.eye(4)
    m[:3, 0] = -camera.right
    m[:3, 1] = camera.true_up
    m[:3, 2] = camera.forward
    m[:3, 3] = camera.position
    return m


def sensor_dict(mi, camera: Camera, width: int, height: int, spp: int) -> dict:
    return {
        "type": "perspective",
        "fov_axis": "y",
        "fov": float(camera.fov_deg),
        "near_clip": float(camera.near),
        "far_clip": float(camera.far),
        "to_world": mi.ScalarTransform4f(sensor_to_world(camera)),
        "sampler": {"type": "independent", "sample_count": int(spp)},
        "film": {"type": "hdrfilm", "width": int(width), "height": int(height), "pixel_format": "rgb",
                 "component_format": "float32", "rfilter": {"type": "box"}},
    }


def _frame_to_world(position, direction) -> np.ndarray:
    """A 4x4 with +z along ``direction`` at ``position`` (for spot lights)."""
    z = np.asarray(direction, np.float64)
    z = z / np.linalg.norm(z)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, position
    return m


def spot_falloff_texture(light) -> np.ndarray:
    """clipgi's smoothstep-in-cos falloff as Mitsuba's spot texture: texel (i, j) sees the local direction
    (x, y, 1) with x, y = (2 uv - 1) tan(outer) (Mitsuba's spot uv mapping)."""
    n = SPOT_FALLOFF_TEXELS
    t = math.tan(math.radians(light.outer_angle_deg))
    c = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * t
    x, y = np.meshgrid(c, c)
    cos_angle = 1.0 / np.sqrt(1.0 + x * x + y * y)
    return light.falloff(cos_angle).astype(np.float32)[:, :, None]


def _spot_dict(mi, light) -> dict:
    d = {"type": "spot", "intensity": _rgb(light.intensity),
         "to_world": mi.ScalarTransform4f(_frame_to_world(light.position, light.direction))}
    outer = max(light.outer_angle_deg, 2 * SPOT_RAMP_DEG)
    d["cutoff_angle"] = float(outer)
    if outer <= SPOT_TEXTURE_MAX_OUTER_DEG:
        d["beam_width"] = float(outer - SPOT_RAMP_DEG)
        d["texture"] = _bitmap(mi, spot_falloff_texture(light), filter_type="bilinear")
        d["texture"]["wrap_mode"] = "clamp"
    else:
        d["beam_width"] = float(min(light.inner_angle_deg, outer - SPOT_RAMP_DEG))
    return d


def _warn_range(kind: str, light) -> None:
    if light.range is not None:
        warnings.warn(f"{kind} at {light.position}: range={light.range} m is ignored by the Mitsuba "
                      "reference (physical inverse-square falloff everywhere)", stacklevel=3)


def env_to_world(sky: EnvironmentSky) -> np.ndarray:
    """Mitsuba envmap to_world for clipgi's world_from_env (see the module docstring)."""
    m = np.eye(4)
    m[:3, :3] = np.asarray(sky.world_from_env, np.float64) @ ENV_HALF_TURN
    return m


def envmap_pixels(sky: EnvironmentSky) -> np.ndarray:
    """The pixels for Mitsuba's envmap so that it reproduces clipgi's nearest-texel lat-long lookup.

    clipgi: row i covers v in [i/H, (i+1)/H), column j covers u in [j/W, (j+1)/W) (piecewise constant).
    Mitsuba interpolates bilinearly, with column centres at u = (c + 1/2)/W' but ROW centres at
    v = r/(H' - 1) (first and last rows on the poles). So the map is resampled k times finer (k so that
    H' = kH >= ENV_MIN_ROWS): Mitsuba row r takes clipgi's row floor(H r/(H' - 1)), column c clipgi's column
    floor(c/k). Both then agree exactly at clipgi texel centres and differ only in bands 1/H' wide at texel
    edges (and for H >= ENV_MIN_ROWS, k = 1: a shift of at most half a texel)."""
    p = sky.texture.rgba[:, :, :3] * np.asarray(sky.scale, np.float32)
    h, w = p.shape[:2]
    k = max(1, math.ceil(ENV_MIN_ROWS / h))
    if k == 1:
        return np.ascontiguousarray(p, np.float32)
    rows_out = k * h
    rows = np.minimum((np.arange(rows_out) * h) // (rows_out - 1), h - 1)
    cols = np.arange(k * w) // k
    return np.ascontiguousarray(p[rows][:, cols], np.float32)


def sky_dict(mi, sky) -> dict | None:
    if isinstance(sky, UniformSky):
        if max(sky.radiance) <= 0.0:
            return None
        return {"type": "constant", "radiance": _rgb(sky.radiance)}
    if isinstance(sky, EnvironmentSky):
        return {"type": "envmap", "bitmap": mi.Bitmap(envmap_pixels(sky)),
                "to_world": mi.ScalarTransform4f(env_to_world(sky))}
    if isinstance(sky, HosekWilkieSky):
        if sky.sun_direction[1] > 0.0:
            return {"type": "sunsky", "sun_direction": mi.ScalarVector3f(sky.sun_direction),
                    "to_world": mi.ScalarTransform4f(SUNSKY_TO_WORLD), "turbidity": float(sky.turbidity),
                    "albedo": _rgb(sky.ground_albedo), "sun_scale": 0.0, "sky_scale": CIE_Y_INTEGRAL_NM}
        w, h = TWILIGHT_ENV_SIZE
        u, v = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
        phi, theta = (u - 0.5) * 2 * math.pi, v * math.pi
        d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
        px = sky.radiance_in(d.reshape(-1, 3)).reshape(h, w, 3)
        # same lat-long convention as an EnvironmentSky with world_from_env = I
        return {"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(px, np.float32)),
                "to_world": mi.ScalarTransform4f(np.diag([-1.0, 1.0, -1.0, 1.0]))}
    raise TypeError(f"unsupported sky {type(sky).__name__}")


def to_mitsuba(scene: Scene, camera: Camera | None = None, *, width: int | None = None,
               height: int | None = None, spp: int = 64, max_depth: int = -1, diffuse_only: bool = True,
               point_light_spheres: bool = True, variant: str | None = None) -> dict:
    """A ``mi.load_dict``-able dictionary of ``scene`` (and ``camera``, default ``scene.camera``) with a
    "path" integrator. ``max_depth`` -1 = unbounded path length (Russian roulette ends paths).
    ``point_light_spheres``: point lights with radius > 0 become glowing spheres (soft shadows); when
    False they stay delta lights (what the irradiance reference needs to exclude them)."""
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a clipgi.Scene, got {type(scene).__name__}")
    if not (isinstance(max_depth, (int, np.integer)) and (max_depth == -1 or max_depth >= 1)):
        raise ValueError(f"max_depth must be -1 (unbounded) or >= 1, got {max_depth!r}")
    if int(spp) < 1:
        raise ValueError(f"spp must be >= 1, got {spp}")
    mi = activate(variant)
    out: dict = {"type": "scene", "integrator": {"type": "path", "max_depth": int(max_depth)}}
    for item in scene.draw_items():
        mesh = item.mesh
        if mesh.triangle_count == 0:
            continue
        p, f, n = _world_mesh_arrays(mesh.vertices, mesh.faces, mesh.normals, item.world_from_object)
        out[f"mesh_{item.object_id}"] = make_mesh(
            mi, f"{mesh.name}#{item.object_id}", p, f, normals=n, uvs=mesh.uvs,
            bsdf=material_bsdf(mi, mesh.material, diffuse_only), emission=mesh.material.emission)
    for hid, hm in scene.heightmaps.items():
        v, f, uv = hm.to_mesh_arrays()
        out[f"heightmap_{hid}"] = make_mesh(mi, f"{hm.name}#{hid}", v, f.astype(np.uint32), uvs=uv,
                                            bsdf=material_bsdf(mi, hm.material(), diffuse_only))
    if scene.sun is not None and max(scene.sun.irradiance) > 0.0:
        out["sun"] = {"type": "directional", "direction": [-c for c in scene.sun.direction],
                      "irradiance": _rgb(scene.sun.irradiance)}
    sky = sky_dict(mi, scene.sky)
    if sky is not None:
        out["sky"] = sky
    for lid, light in scene.point_lights.items():
        _warn_range("PointLight", light)
        if point_light_spheres and light.radius > 0.0:
            radiance = np.asarray(light.intensity) / (math.pi * light.radius ** 2)
            out[f"point_{lid}"] = {"type": "sphere", "center": list(light.position), "radius": light.radius,
                                   "bsdf": {"type": "diffuse", "reflectance": _rgb((0.0, 0.0, 0.0))},
                                   "emitter": {"type": "area", "radiance": _rgb(radiance)}}
        else:
            out[f"point_{lid}"] = {"type": "point", "position": list(light.position),
                                   "intensity": _rgb(light.intensity)}
    for lid, light in scene.spot_lights.items():
        _warn_range("SpotLight", light)
        out[f"spot_{lid}"] = _spot_dict(mi, light)
    camera = camera if camera is not None else scene.camera
    if camera is not None:
        w = int(width if width is not None else camera.width)
        h = int(height if height is not None else camera.height)
        if w < 1 or h < 1:
            raise ValueError(f"image size must be positive, got {w}x{h}")
        out["sensor"] = sensor_dict(mi, camera, w, h, spp)
    return out
