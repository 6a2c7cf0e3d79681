"""pbrt-v4 scene loader (the subset used by Bitterli's scenes as converted for pbrt-v4).

Coordinates. pbrt renders camera-space +x to the image right, +y up and looks along +z. Our Camera is
OpenGL-like: right = forward x up. A pbrt file's world therefore matches our right-handed convention
exactly when its camera matrix mirrors (det(camera_from_world) < 0; true for the Tungsten-converted
scenes, which are right-handed with +y up): then world_from_pbrt = I. Otherwise (e.g. a LookAt camera)
we mirror the world with world_from_pbrt = diag(1, 1, -1) so that our Camera sees the image pbrt
renders, not its mirror image. Which axis is up is the file's business (Y for the shipped scenes).
Every transform we store is ``world_from_pbrt @ CTM``; face winding is reversed where that flips
handedness (XOR ReverseOrientation), and faces are turned to agree with the shading normals "N", as
pbrt's FaceForward does, so an area light emits on the side pbrt emits from.

Camera "perspective": pbrt's "fov" spans the SHORTER image axis; ours is vertical:
fov_v = fov when xres >= yres, else 2 atan(tan(fov / 2) * yres / xres). Film x/yresolution give the size.

Units. pbrt-v4 normalizes every "rgb" light spectrum by the luminance of the colour space's illuminant,
so an "rgb L [a b c]" carries linear RGB radiance (a, b, c) times "scale":
- AreaLightSource "diffuse": emission = L * scale (W/(m^2 sr)); "power" P sets
  L = L / Y(L) * P / (pi * area * sides); "twosided" is recorded in material.extra.
- LightSource "distant" -> Sun: direction = normalize(from - to) (toward the light), irradiance =
  L * scale (W/m^2 on a surface facing it); "illuminance" E sets L / Y(L) * E.
- "point" -> PointLight at "from", intensity I * scale (W/sr); "power" P -> I / Y(I) * P / (4 pi).
- "spot" -> SpotLight (coneangle, conedelta; "power" P -> I / Y(I) * P / (2 pi (1 - (ci + co) / 2))).
- "infinite": "L" -> UniformSky(L * scale) ("illuminance" E -> L / Y(L) * E / pi); "filename" ->
  EnvironmentSky resampled to lat-long in the world frame (see envmap.py), times scale.
Y(c) is the Rec. 709 luminance. "blackbody" spectra are taken as white of luminance 1 (warned).

Materials (pbrt type in material.extra["pbrt_type"], all double-sided like pbrt's):
- diffuse: reflectance (rgb, float or imagemap texture; default 0.5).
- coateddiffuse: base colour = reflectance, roughness from the coating.
- conductor: metalness 1, base colour = "reflectance" or the normal-incidence Fresnel of eta/k,
  F0 = ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2) per channel (named metal spectra use tabulated F0).
- dielectric / thindielectric: glass: opacity = F0 = ((eta - 1) / (eta + 1))^2 (0.04 for 1.5).
- interface: invisible (opacity 0). Other types warn and become grey diffuse.
Roughness: pbrt's u/vroughness are Trowbridge-Reitz alpha when remaproughness is false, and are
remapped alpha = sqrt(r) when true (the default); our roughness is perceptual: sqrt(alpha).
Textures: "imagemap" (sRGB for 8-bit files unless "encoding" is "linear"; float files linear), times
"scale"; a missing image warns naming the file and the material falls back to its base colour.
pbrt's image v = 0 is the bottom row, as ours: uvs are used as they are.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import Camera
from ..lights import EnvironmentSky, PointLight, SpotLight, Sun, UniformSky
from ..material import Material
from ..mesh import Mesh
from ..scene import Scene
from ..texture import Texture
from .common import clamp_color, fail, is_mirror, luminance, read_texture, unit, warn
from .envmap import resample_to_latlong
from .pbrt_syntax import Directive, read_directives
from .ply import read_ply

MIRROR_Z = np.diag([1.0, 1.0, -1.0, 1.0])
DEFAULT_FOV_DEG = 90.0
DEFAULT_RESOLUTION = (1280, 720)
DEFAULT_REFLECTANCE = 0.5
DEFAULT_ETA = 1.5
# Normal-incidence reflectance (linear sRGB) of pbrt's named metal spectra (Hoffman's table).
METAL_F0 = {
    "Cu": (0.955, 0.638, 0.538),
    "Au": (1.0, 0.766, 0.336),
    "Ag": (0.972, 0.960, 0.915),
    "Al": (0.913, 0.922, 0.924),
    "CuZn": (0.910, 0.778, 0.423),
    "Cr": (0.549, 0.556, 0.554),
}
SPHERE_SEGMENTS = (32, 16)  # tessellation of analytic spheres / disks (azimuth, polar)


# -- small helpers --------------------------------------------------------------------------------
def pbrt_matrix(values) -> np.ndarray:
    """pbrt's Transform / ConcatTransform list is column-major: the last 4 hold the translation."""
    return np.asarray(values, np.float64).reshape(4, 4).T


def rotate(angle_deg: float, axis) -> np.ndarray:
    a = unit(axis)
    if not np.any(a):
        return np.eye(4)
    x, y, z = a
    s, c = math.sin(math.radians(angle_deg)), math.cos(math.radians(angle_deg))
    m = np.eye(4)
    m[:3, :3] = [
        [x * x + (1 - x * x) * c, x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [x * y * (1 - c) + z * s, y * y + (1 - y * y) * c, y * z * (1 - c) - x * s],
        [x * z * (1 - c) - y * s, y * z * (1 - c) + x * s, z * z + (1 - z * z) * c],
    ]
    return m


def look_at(eye, look, up) -> np.ndarray:
    """pbrt's LookAt: camera_from_world with camera +z toward ``look`` and right = up x dir."""
    eye, look, up = (np.asarray(v, np.float64) for v in (eye, look, up))
    d = unit(look - eye)
    right = np.cross(unit(up), d)
    if np.linalg.norm(right) < 1e-12:
        raise ValueError("LookAt: up is parallel to the view direction")
    right = unit(right)
    new_up = np.cross(d, right)
    world_from_camera = np.eye(4)
    world_from_camera[:3, 0], world_from_camera[:3, 1], world_from_camera[:3, 2] = right, new_up, d
    world_from_camera[:3, 3] = eye
    return np.linalg.inv(world_from_camera)


class Params:
    """Typed access to a directive's parameters, with the directive for messages."""

    def __init__(self, path, d: Directive):
        self.path, self.d, self.p = path, d, d.params
        self.used: set[str] = set()

    def where(self) -> str:
        return f"line {self.d.line}: {self.d.name} {' '.join(map(str, self.d.args[:1]))!s}"

    def has(self, name: str) -> bool:
        return name in self.p

    def type(self, name: str) -> str | None:
        return self.p[name].type if name in self.p else None

    def floats(self, name: str, default=None) -> np.ndarray | None:
        if name not in self.p:
            return None if default is None else np.asarray(default, np.float64)
        vals = self.p[name].values
        try:
            return np.asarray([float(v) for v in vals], np.float64)
        except (TypeError, ValueError):
            raise fail(self.path, f"{self.where()}: parameter {name!r} must be numbers") from None

    def float(self, name: str, default: float) -> float:
        a = self.floats(name)
        if a is None or a.size == 0:
            return default
        if not math.isfinite(a[0]):
            raise fail(self.path, f"{self.where()}: parameter {name!r} is not finite")
        return float(a[0])

    def string(self, name: str, default: str | None = None) -> str | None:
        if name not in self.p or not self.p[name].values:
            return default
        return str(self.p[name].values[0])

    def bool(self, name: str, default: bool) -> bool:
        if name not in self.p or not self.p[name].values:
            return default
        v = self.p[name].values[0]
        return v is True or str(v).lower() == "true"

    def point(self, name: str, default) -> np.ndarray:
        a = self.floats(name, default)
        if a.size != 3 or not np.all(np.isfinite(a)):
            raise fail(self.path, f"{self.where()}: parameter {name!r} must be 3 finite numbers")
        return a

    def color(self, name: str, default):
        """An RGB colour from 'rgb'/'color', a 'float', a 'blackbody' (white) or a 'spectrum'
        (named or sampled: grey default, warned); None when absent."""
        if name not in self.p:
            return None if default is None else np.asarray(default, np.float64)
        prm = self.p[name]
        if prm.type in ("rgb", "color"):
            a = self.floats(name)
            if a.size != 3 or not np.all(np.isfinite(a)):
                raise fail(self.path, f"{self.where()}: rgb parameter {name!r} needs 3 finite numbers")
            return a
        if prm.type == "float":
            return np.repeat(self.float(name, 0.0), 3)
        if prm.type == "blackbody":
            warn(self.path, f"{self.where()}: blackbody {name!r} taken as white of luminance 1")
            return np.ones(3)
        if prm.type == "spectrum":
            warn(self.path, f"{self.where()}: spectrum {name!r} ({prm.values[:2]}...) approximated")
            return None if default is None else np.asarray(default, np.float64)
        return None if default is None else np.asarray(default, np.float64)


@dataclass
class TextureDef:
    texture: Texture | None  # None: constant / missing image
    scale: np.ndarray  # multiplies texture or gives the constant colour


@dataclass
class GraphicsState:
    ctm: np.ndarray
    material: Material
    area_light: Params | None = None
    reverse_orientation: bool = False

    def copy(self) -> GraphicsState:
        return GraphicsState(self.ctm.copy(), self.material, self.area_light, self.reverse_orientation)


@dataclass
class ShapeData:
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    name: str


# -- the builder ----------------------------------------------------------------------------------
class PbrtBuilder:
    def __init__(self, path: Path):
        self.path = path
        self.base = path.parent
        self.scene = Scene(path.stem)
        self.gs = GraphicsState(np.eye(4), self._default_material())
        self.stack: list[tuple[str, GraphicsState]] = []
        self.named_materials: dict[str, Material] = {}
        self.textures: dict[str, TextureDef] = {}
        self.coord_systems: dict[str, np.ndarray] = {}
        self.camera_from_world: np.ndarray | None = None
        self.camera_params: Params | None = None
        self.film: Params | None = None
        self.world_from_pbrt = np.eye(4)
        self.ply_cache: dict[Path, dict] = {}
        self.objects: dict[str, list] = {}  # name -> [(ShapeData, Material, ctm)]
        self.object_ids: dict[str, list[int]] = {}  # name -> placed mesh ids (first instance)
        self.current_object: str | None = None
        self.suns: list[Sun] = []
        self.sky_set = False
        self.in_world = False

    @staticmethod
    def _default_material() -> Material:
        return Material(
            name="pbrt-default", base_color=(DEFAULT_REFLECTANCE,) * 3, extra={"pbrt_type": "diffuse"}
        )

    # -- directive dispatch -----------------------------------------------------------------------
    def run(self, directives: list[Directive]) -> Scene:
        for d in directives:
            handler = getattr(self, "do_" + d.name, None)
            if handler is None:
                warn(self.path, f"line {d.line}: directive {d.name!r} is not used by clipgi; ignored")
                continue
            try:
                handler(d, Params(self.path, d))
            except (ValueError, np.linalg.LinAlgError) as e:
                if getattr(e, "path", None):
                    raise
                raise fail(self.path, f"line {d.line}: {d.name}: {e}") from None
        return self.finish()

    # transforms
    def do_Identity(self, d, p):
        self.gs.ctm = np.eye(4)

    def do_Transform(self, d, p):
        self.gs.ctm = pbrt_matrix(d.args)

    def do_ConcatTransform(self, d, p):
        self.gs.ctm = self.gs.ctm @ pbrt_matrix(d.args)

    def do_Translate(self, d, p):
        m = np.eye(4)
        m[:3, 3] = d.args
        self.gs.ctm = self.gs.ctm @ m

    def do_Scale(self, d, p):
        self.gs.ctm = self.gs.ctm @ np.diag([*d.args, 1.0])

    def do_Rotate(self, d, p):
        self.gs.ctm = self.gs.ctm @ rotate(d.args[0], d.args[1:4])

    def do_LookAt(self, d, p):
        a = d.args
        self.gs.ctm = self.gs.ctm @ look_at(a[0:3], a[3:6], a[6:9])

    def do_CoordinateSystem(self, d, p):
        self.coord_systems[d.args[0]] = self.gs.ctm.copy()

    def do_CoordSysTransform(self, d, p):
        if d.args[0] not in self.coord_systems:
            warn(self.path, f"line {d.line}: unknown coordinate system {d.args[0]!r}; ignored")
            return
        self.gs.ctm = self.coord_systems[d.args[0]].copy()

    def do_ReverseOrientation(self, d, p):
        self.gs.reverse_orientation = not self.gs.reverse_orientation

    def do_TransformTimes(self, d, p):
        pass  # motion blur: we keep the start transform

    def do_ActiveTransform(self, d, p):
        if d.args[0] != "All":
            warn(self.path, f"line {d.line}: ActiveTransform {d.args[0]} (motion blur) ignored")

    # state blocks
    def do_AttributeBegin(self, d, p):
        self.stack.append(("attribute", self.gs.copy()))

    def do_AttributeEnd(self, d, p):
        self._pop("attribute", d)

    def do_TransformBegin(self, d, p):
        self.stack.append(("transform", self.gs.copy()))

    def do_TransformEnd(self, d, p):
        self._pop("transform", d)

    def _pop(self, kind: str, d: Directive):
        if not self.stack:
            warn(self.path, f"line {d.line}: unmatched {d.name}; ignored")
            return
        k, saved = self.stack.pop()
        if k != kind:
            warn(self.path, f"line {d.line}: {d.name} closes a {k} block")
        if kind == "transform" and k == "transform":
            self.gs.ctm = saved.ctm
        else:
            self.gs = saved

    def do_WorldBegin(self, d, p):
        # The camera's handedness decides whether the world must be mirrored (module docstring);
        # pbrt's default camera is the identity (not mirrored).
        cam = self.camera_from_world if self.camera_from_world is not None else np.eye(4)
        if not np.all(np.isfinite(cam)) or abs(np.linalg.det(cam[:3, :3])) < 1e-30:
            raise fail(self.path, f"line {d.line}: the camera transform is singular or not finite")
        self.world_from_pbrt = np.eye(4) if is_mirror(cam) else MIRROR_Z.copy()
        self.in_world = True
        self.gs.ctm = np.eye(4)
        self.coord_systems["world"] = np.eye(4)

    def do_WorldEnd(self, d, p):
        pass

    # rendering options
    def do_Camera(self, d, p):
        self.camera_from_world = self.gs.ctm.copy()
        self.camera_params = p
        self.coord_systems["camera"] = np.linalg.inv(self.camera_from_world)
        if d.args[0] != "perspective":
            warn(self.path, f"line {d.line}: camera {d.args[0]!r} approximated by a perspective camera")

    def do_Film(self, d, p):
        self.film = p

    def _ignore(self, d, p):
        pass

    do_Sampler = do_Integrator = do_PixelFilter = do_Accelerator = do_ColorSpace = do_Option = _ignore
    do_MakeNamedMedium = do_MediumInterface = do_Attribute = _ignore

    # textures and materials
    def do_Texture(self, d, p):
        name, _kind, cls = d.args
        if cls == "imagemap":
            fn = p.string("filename")
            scale = p.float("scale", 1.0)
            tex = None
            if fn is None:
                warn(self.path, f"line {d.line}: texture {name!r} has no filename")
            else:
                f = self.base / fn
                if not f.is_file():
                    warn(
                        self.path,
                        f"line {d.line}: texture {name!r}: image {fn!r} not found; the material "
                        "falls back to its base colour",
                    )
                else:
                    enc = (p.string("encoding", "sRGB") or "sRGB").lower()
                    try:
                        tex = read_texture(f, srgb=enc != "linear")
                    except Exception as e:  # noqa: BLE001 - unreadable image: base colour
                        warn(
                            self.path,
                            f"line {d.line}: texture {name!r}: image {fn!r} unreadable ({e}); "
                            "using the base colour",
                        )
                    if tex is not None and p.bool("invert", False):
                        tex = Texture(1.0 - np.clip(tex.pixels, 0, 1), tex.path)
            self.textures[name] = TextureDef(
                tex, np.repeat(scale, 3) if tex is not None else np.repeat(DEFAULT_REFLECTANCE, 3)
            )
        elif cls == "constant":
            self.textures[name] = TextureDef(None, p.color("value", (1.0, 1.0, 1.0)))
        elif cls == "scale" and p.type("tex") == "texture" and p.string("tex") in self.textures:
            base = self.textures[p.string("tex")]
            s = p.color("scale", (1.0, 1.0, 1.0))
            self.textures[name] = TextureDef(base.texture, base.scale * s)
        else:
            a, b = p.color("tex1", (1.0, 1.0, 1.0)), p.color("tex2", (0.0, 0.0, 0.0))
            warn(self.path, f"line {d.line}: texture class {cls!r} approximated by a constant")
            self.textures[name] = TextureDef(
                None, (a + b) / 2 if cls == "checkerboard" else np.repeat(DEFAULT_REFLECTANCE, 3)
            )

    def _reflectance(self, p: Params, names=("reflectance", "Kd"), default=DEFAULT_REFLECTANCE):
        """(base colour, texture or None) from the first parameter present in ``names``."""
        for n in names:
            if not p.has(n):
                continue
            if p.type(n) == "texture":
                t = self.textures.get(p.string(n))
                if t is None:
                    warn(self.path, f"{p.where()}: unknown texture {p.string(n)!r}; base colour used")
                    return clamp_color(default), None
                return clamp_color(t.scale), t.texture
            c = p.color(n, (default,) * 3)
            return clamp_color(c), None
        return clamp_color(default), None

    def _roughness(self, p: Params, default: float = 0.0) -> float:
        if p.has("roughness"):
            au = av = p.float("roughness", default)
        else:
            au, av = p.float("uroughness", default), p.float("vroughness", default)
        r = 0.5 * (max(au, 0.0) + max(av, 0.0))
        alpha = math.sqrt(r) if p.bool("remaproughness", True) else r
        return float(np.clip(math.sqrt(alpha), 0.0, 1.0))

    def _conductor_f0(self, p: Params, prefix: str = "") -> tuple:
        if p.has(prefix + "reflectance"):
            return self._reflectance(p, (prefix + "reflectance",), 1.0)[0]
        eta, k = p.p.get(prefix + "eta"), p.p.get(prefix + "k")
        if eta is not None and eta.type == "spectrum" and eta.values and isinstance(eta.values[0], str):
            metal = eta.values[0].replace("metal-", "").replace("-eta", "")
            return METAL_F0.get(metal, METAL_F0["Cu"])
        if eta is None and k is None:
            return METAL_F0["Cu"]  # pbrt's default conductor is copper
        n = p.color(prefix + "eta", (1.0, 1.0, 1.0))
        kk = p.color(prefix + "k", (0.0, 0.0, 0.0))
        if n is None or kk is None:
            return METAL_F0["Cu"]
        f0 = ((n - 1) ** 2 + kk**2) / ((n + 1) ** 2 + kk**2)  # Fresnel at normal incidence
        return clamp_color(f0)

    def _material(self, name: str, mtype: str, p: Params) -> Material:
        extra = {"pbrt_type": mtype}
        aliases = {
            "matte": "diffuse",
            "plastic": "coateddiffuse",
            "substrate": "coateddiffuse",
            "metal": "conductor",
            "glass": "dielectric",
            "uber": "coateddiffuse",
            "mirror": "conductor",
        }
        kind = aliases.get(mtype, mtype)
        kw: dict = {}
        if kind == "diffuse" or kind == "diffusetransmission":
            kw["base_color"], kw["base_color_texture"] = self._reflectance(
                p, default=DEFAULT_REFLECTANCE if kind == "diffuse" else 0.25
            )
        elif kind == "coateddiffuse":
            kw["base_color"], kw["base_color_texture"] = self._reflectance(p)
            kw["roughness"] = self._roughness(p, 0.0)
        elif kind in ("conductor", "coatedconductor"):
            prefix = "conductor." if kind == "coatedconductor" else ""
            if mtype == "mirror":
                kw["base_color"] = self._reflectance(p, ("Kr",), 0.9)[0]
            else:
                kw["base_color"] = self._conductor_f0(p, prefix)
            kw["metalness"] = 1.0
            kw["roughness"] = self._roughness(p, 0.0) if mtype != "mirror" else 0.0
        elif kind in ("dielectric", "thindielectric"):
            eta = p.float("eta", DEFAULT_ETA) if p.type("eta") == "float" else DEFAULT_ETA
            extra["eta"] = eta
            kw["base_color"] = (1.0, 1.0, 1.0)
            kw["opacity"] = float(np.clip(((eta - 1) / (eta + 1)) ** 2, 0.0, 1.0))  # F0 of the glass
            kw["roughness"] = self._roughness(p, 0.0)
        elif kind == "interface":
            kw["opacity"] = 0.0
        elif kind == "mix":
            names = [str(v) for v in (p.p["materials"].values if p.has("materials") else [])]
            first = next((self.named_materials[n] for n in names if n in self.named_materials), None)
            warn(self.path, f"{p.where()}: 'mix' material approximated by its first material")
            if first is not None:
                return dataclasses.replace(first, name=name, extra={**first.extra, "pbrt_type": "mix"})
        else:
            warn(self.path, f"{p.where()}: material type {mtype!r} approximated as diffuse")
            kw["base_color"], kw["base_color_texture"] = self._reflectance(p)
        return Material(name=name, double_sided=True, extra=extra, **kw)

    def do_Material(self, d, p):
        self.gs.material = self._material(d.args[0], d.args[0], p)

    def do_MakeNamedMaterial(self, d, p):
        mtype = p.string("type")
        if mtype is None:
            raise fail(self.path, f'line {d.line}: MakeNamedMaterial {d.args[0]!r} has no "string type"')
        self.named_materials[d.args[0]] = self._material(d.args[0], mtype, p)

    def do_NamedMaterial(self, d, p):
        m = self.named_materials.get(d.args[0])
        if m is None:
            warn(self.path, f"line {d.line}: unknown material {d.args[0]!r}; default used")
            m = self._default_material()
        self.gs.material = m

    # lights
    def do_AreaLightSource(self, d, p):
        if d.args[0] != "diffuse":
            warn(self.path, f"line {d.line}: area light {d.args[0]!r} treated as 'diffuse'")
        self.gs.area_light = p

    def _world_dir(self, v) -> np.ndarray:
        return unit((self.world_from_pbrt @ self.gs.ctm)[:3, :3] @ np.asarray(v, np.float64))

    def _world_point(self, v) -> np.ndarray:
        return (self.world_from_pbrt @ self.gs.ctm @ np.append(np.asarray(v, np.float64), 1.0))[:3]

    def do_LightSource(self, d, p):
        kind = d.args[0]
        scale = p.float("scale", 1.0)
        if kind == "distant":
            L = p.color("L", (1.0, 1.0, 1.0)) * scale
            if p.has("illuminance"):
                L = L / max(luminance(L), 1e-30) * p.float("illuminance", 1.0)
            frm, to = p.point("from", (0, 0, 0)), p.point("to", (0, 0, 1))
            if np.linalg.norm(frm - to) < 1e-12:
                raise fail(self.path, f"line {d.line}: distant light has from == to")
            self.suns.append(Sun(direction=self._world_dir(frm - to), irradiance=np.maximum(L, 0)))
        elif kind in ("point", "spot", "goniometric", "projection"):
            intensity = p.color("I", (1.0, 1.0, 1.0)) * scale
            pos = self._world_point(p.point("from", (0, 0, 0)))
            if kind == "spot":
                cone, delta = p.float("coneangle", 30.0), p.float("conedelta", 5.0)
                ci, co = math.cos(math.radians(max(cone - delta, 0))), math.cos(math.radians(cone))
                if p.has("power"):
                    k_e = 2 * math.pi * ((1 - ci) + (ci - co) / 2)
                    intensity = intensity / max(luminance(intensity), 1e-30) * p.float("power", 1.0) / k_e
                to = p.point("to", (0, 0, 1))
                direction = self._world_dir(to - p.point("from", (0, 0, 0)))
                self.scene.add(
                    SpotLight(pos, direction, np.maximum(intensity, 0), max(cone - delta, 0.0), cone)
                )
            else:
                if kind != "point":
                    warn(self.path, f"line {d.line}: {kind} light approximated by a point light")
                if p.has("power"):
                    intensity = (
                        intensity / max(luminance(intensity), 1e-30) * p.float("power", 1.0) / (4 * math.pi)
                    )
                self.scene.add(PointLight(pos, np.maximum(intensity, 0)))
        elif kind == "infinite":
            self._infinite(d, p, scale)
        else:
            warn(self.path, f"line {d.line}: light type {kind!r} not supported; skipped")

    def _infinite(self, d, p, scale: float):
        if self.sky_set:
            warn(self.path, f"line {d.line}: several infinite lights; only the first is used")
            return
        fn = p.string("filename")
        if fn is None:
            L = p.color("L", (1.0, 1.0, 1.0)) * scale
            if p.has("illuminance"):
                L = L / max(luminance(L), 1e-30) * p.float("illuminance", 1.0) / math.pi
            self.scene.sky = UniformSky(np.maximum(L, 0))
            self.sky_set = True
            return
        f = self.base / fn
        if not f.is_file():
            warn(self.path, f"line {d.line}: environment image {fn!r} not found; infinite light skipped")
            return
        img = read_texture(f).rgba[:, :, :3]
        mapping = "equal-area" if img.shape[0] == img.shape[1] else "latlong-z"
        # world dir -> pbrt world (world_from_pbrt is its own inverse) -> light frame
        light_from_world = np.linalg.inv(self.gs.ctm[:3, :3]) @ self.world_from_pbrt[:3, :3]
        latlong = resample_to_latlong(img, light_from_world, mapping)
        if p.has("illuminance"):
            warn(self.path, f"line {d.line}: 'illuminance' of an image infinite light ignored (scale used)")
        self.scene.sky = EnvironmentSky(Texture(latlong, str(f)), scale=(scale,) * 3)
        self.sky_set = True

    # shapes and instances
    def do_ObjectBegin(self, d, p):
        self.stack.append(("attribute", self.gs.copy()))
        if self.current_object is not None:
            warn(self.path, f"line {d.line}: ObjectBegin inside object {self.current_object!r}")
        self.current_object = d.args[0]
        self.objects[d.args[0]] = []

    def do_ObjectEnd(self, d, p):
        self.current_object = None
        self._pop("attribute", d)

    def do_ObjectInstance(self, d, p):
        name = d.args[0]
        if name not in self.objects:
            raise fail(self.path, f"line {d.line}: ObjectInstance of undefined object {name!r}")
        world_from_instance = self.world_from_pbrt @ self.gs.ctm
        if name not in self.object_ids:
            ids = []
            for shape, mat, ctm, rev in self.objects[name]:
                ids.append(self._add_mesh(shape, mat, world_from_instance @ ctm, rev))
            self.object_ids[name] = ids
        else:
            for mid, (_shape, _mat, ctm, _rev) in zip(self.object_ids[name], self.objects[name]):
                self.scene.add_instance(mid, world_from_instance @ ctm)

    def do_Shape(self, d, p):
        shape = self._shape_data(d, p)
        if shape is None or len(shape.faces) == 0:
            return
        mat = self.gs.material
        if self.gs.area_light is not None:
            if self.current_object is not None:
                warn(
                    self.path,
                    f"line {d.line}: area lights inside object instances are not supported "
                    "(as in pbrt); emission dropped",
                )
            else:
                mat = self._emissive(mat, self.gs.area_light, shape)
        if p.has("alpha") and p.type("alpha") == "float" and p.float("alpha", 1.0) <= 0.0:
            mat = dataclasses.replace(mat, opacity=0.0)
        if self.current_object is not None:
            self.objects[self.current_object].append(
                (shape, mat, self.gs.ctm.copy(), self.gs.reverse_orientation)
            )
            return
        self._add_mesh(shape, mat, self.world_from_pbrt @ self.gs.ctm, self.gs.reverse_orientation)

    def _emissive(self, mat: Material, al: Params, shape: ShapeData) -> Material:
        L = al.color("L", (1.0, 1.0, 1.0)) * al.float("scale", 1.0)
        two_sided = al.bool("twosided", False)
        if al.has("power"):
            m = self.world_from_pbrt @ self.gs.ctm
            v = shape.vertices @ m[:3, :3].T
            f = shape.faces
            area = (
                0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
            )
            L = (
                L
                / max(luminance(L), 1e-30)
                * al.float("power", 1.0)
                / (math.pi * max(area, 1e-30) * (2 if two_sided else 1))
            )
        return dataclasses.replace(
            mat,
            emission=clamp_color(L, hi=np.inf),
            extra={**mat.extra, "area_light": True, "emission_two_sided": two_sided},
        )

    def _add_mesh(self, shape: ShapeData, mat: Material, world_from_object: np.ndarray, reverse: bool) -> int:
        faces = orient_faces(
            shape.vertices,
            shape.faces,
            shape.normals,
            world_from_object,
            reverse ^ is_mirror(world_from_object),
        )
        mesh = Mesh(
            shape.vertices,
            faces,
            material=mat,
            normals=shape.normals,
            uvs=shape.uvs,
            name=shape.name,
            transform=world_from_object,
        )
        return self.scene.add(mesh)

    def _shape_data(self, d: Directive, p: Params) -> ShapeData | None:
        kind = d.args[0]
        name = f"{kind}@{d.line}"
        if kind == "plymesh":
            fn = p.string("filename")
            if fn is None:
                raise fail(self.path, f'line {d.line}: plymesh without "string filename"')
            f = self.base / fn
            if not f.is_file():
                raise fail(self.path, f"line {d.line}: plymesh file {fn!r} not found (looked in {self.base})")
            if f not in self.ply_cache:
                try:
                    self.ply_cache[f] = read_ply(f)
                except Exception as e:  # noqa: BLE001 - name both files
                    raise fail(self.path, f"line {d.line}: plymesh {fn!r} unreadable: {e}") from None
            ply = self.ply_cache[f]
            if p.has("displacement"):
                warn(self.path, f"line {d.line}: plymesh displacement ignored")
            return ShapeData(ply["vertices"], ply["faces"], ply["normals"], ply["uvs"], Path(fn).stem)
        if kind in ("trianglemesh", "bilinearmesh"):
            P = p.floats("P")
            if P is None or P.size % 3 or P.size == 0:
                raise fail(self.path, f'line {d.line}: {kind} needs "point3 P" with 3 numbers per vertex')
            P = P.reshape(-1, 3)
            idx = p.floats("indices")
            per = 3 if kind == "trianglemesh" else 4
            if idx is None:
                if len(P) != per:
                    raise fail(
                        self.path, f"line {d.line}: {kind} without indices must have exactly {per} vertices"
                    )
                idx = np.arange(per, dtype=np.float64)
            if idx.size % per or np.any(idx != np.round(idx)):
                raise fail(self.path, f"line {d.line}: {kind} indices must be integers, {per} per face")
            idx = idx.astype(np.int64).reshape(-1, per)
            if idx.size and (idx.min() < 0 or idx.max() >= len(P)):
                raise fail(
                    self.path,
                    f"line {d.line}: {kind} index {int(idx.max())} out of range ({len(P)} vertices)",
                )
            if per == 4:  # bilinear patch p00 p10 p01 p11 -> (p00, p10, p11), (p00, p11, p01)
                idx = np.concatenate([idx[:, [0, 1, 3]], idx[:, [0, 3, 2]]])
            N = p.floats("N")
            N = N.reshape(-1, 3) if N is not None and N.size == P.size else None
            uv = p.floats("uv") if p.has("uv") else p.floats("st")
            uv = uv.reshape(-1, 2) if uv is not None and uv.size == 2 * len(P) else None
            return ShapeData(P, idx, N, uv, name)
        if kind in ("sphere", "disk"):
            return tessellate(kind, p, name)
        warn(self.path, f"line {d.line}: shape {kind!r} is not supported; skipped")
        return None

    # -- the end ----------------------------------------------------------------------------------
    def finish(self) -> Scene:
        if self.suns:
            self.suns.sort(key=lambda s: -luminance(s.irradiance))
            if len(self.suns) > 1:
                warn(self.path, f"{len(self.suns)} distant lights; the brightest becomes the sun")
            self.scene.sun = self.suns[0]
        if self.camera_from_world is not None:
            self.scene.camera = self._camera()
        return self.scene

    def _camera(self) -> Camera:
        film = self.film
        xres = int(film.float("xresolution", DEFAULT_RESOLUTION[0])) if film else DEFAULT_RESOLUTION[0]
        yres = int(film.float("yresolution", DEFAULT_RESOLUTION[1])) if film else DEFAULT_RESOLUTION[1]
        if xres < 1 or yres < 1:
            raise fail(self.path, f"Film resolution must be positive, got {xres}x{yres}")
        fov = self.camera_params.float("fov", DEFAULT_FOV_DEG) if self.camera_params else DEFAULT_FOV_DEG
        if not 0 < fov < 180:
            raise fail(self.path, f"Camera fov must be in (0, 180) degrees, got {fov}")
        vfov = pbrt_fov_to_vertical(fov, xres, yres)
        world_from_camera = self.world_from_pbrt @ np.linalg.inv(self.camera_from_world)
        pos = world_from_camera[:3, 3]
        fwd = unit(world_from_camera[:3, :3] @ [0.0, 0.0, 1.0])
        up = unit(world_from_camera[:3, :3] @ [0.0, 1.0, 0.0])
        return Camera(pos, pos + fwd, up, vfov, xres, yres, near=0.01, far=1.0e4)


def pbrt_fov_to_vertical(fov_deg: float, xres: int, yres: int) -> float:
    """pbrt's fov spans the shorter image axis; return the vertical field of view in degrees."""
    if xres >= yres:
        return fov_deg
    return math.degrees(2 * math.atan(math.tan(math.radians(fov_deg) / 2) * yres / xres))


def orient_faces(vertices, faces, normals, world_from_object, flip: bool) -> np.ndarray:
    """Face winding such that the counter-clockwise (front) normal in world space points where pbrt's
    surface normal does: reversed when ``flip`` (ReverseOrientation XOR a handedness-swapping
    transform), then per face turned toward the shading normals when given (pbrt's FaceForward)."""
    f = np.asarray(faces, np.int64)
    if flip:
        f = f[:, ::-1]
    if normals is not None and len(f):
        m = np.asarray(world_from_object, np.float64)
        v = np.asarray(vertices, np.float64) @ m[:3, :3].T
        n = np.asarray(normals, np.float64) @ np.linalg.inv(m[:3, :3])  # normals: inverse transpose
        geo = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        shade = n[f[:, 0]] + n[f[:, 1]] + n[f[:, 2]]
        back = np.einsum("ij,ij->i", geo, shade) < 0
        if np.any(back):
            f = f.copy()
            f[back] = f[back][:, ::-1]
    return np.ascontiguousarray(f)


def tessellate(kind: str, p: Params, name: str) -> ShapeData:
    """Triangles for pbrt's analytic sphere (radius, about the origin) and disk (radius, height,
    facing +z)."""
    na, npol = SPHERE_SEGMENTS
    r = p.float("radius", 1.0)
    if not r > 0:
        raise fail(p.path, f"{p.where()}: radius must be > 0")
    phi = np.linspace(0, 2 * math.pi, na + 1)
    if kind == "sphere":
        theta = np.linspace(0, math.pi, npol + 1)
        t, ph = np.meshgrid(theta, phi, indexing="ij")
        n = np.stack([np.sin(t) * np.cos(ph), np.sin(t) * np.sin(ph), np.cos(t)], -1).reshape(-1, 3)
        uv = np.stack([ph / (2 * math.pi), 1 - t / math.pi], -1).reshape(-1, 2)
        i, j = np.meshgrid(np.arange(npol), np.arange(na), indexing="ij")
        a = i * (na + 1) + j
        b, c, dd = a + 1, a + na + 1, a + na + 2
        faces = np.concatenate(
            [np.stack([a, c, dd], -1).reshape(-1, 3), np.stack([a, dd, b], -1).reshape(-1, 3)]
        )
        area = np.linalg.norm(
            np.cross(n[faces[:, 1]] - n[faces[:, 0]], n[faces[:, 2]] - n[faces[:, 0]]), axis=1
        )
        faces = faces[area > 1e-12]  # drop the degenerate pole triangles
        return ShapeData(n * r, faces, n, uv, name)
    h = p.float("height", 0.0)
    rim = np.stack([r * np.cos(phi[:-1]), r * np.sin(phi[:-1]), np.full(na, h)], -1)
    verts = np.vstack([[0.0, 0.0, h], rim])
    k = np.arange(na)
    faces = np.stack([np.zeros(na, np.int64), 1 + k, 1 + (k + 1) % na], -1)
    return ShapeData(verts, faces, np.tile([0.0, 0.0, 1.0], (na + 1, 1)), None, name)


def load_pbrt(path: Path) -> Scene:
    """Load a pbrt-v4 scene (see the module docstring for the subset and the mapping)."""
    path = Path(path)
    directives = read_directives(path, path.parent)
    builder = PbrtBuilder(path)
    return builder.run(directives)


__all__ = ["load_pbrt", "orient_faces", "pbrt_fov_to_vertical", "tessellate"]
