"""Wavefront OBJ + MTL loader (parsed here; one :class:`Mesh` per material).

Not through trimesh: trimesh 5.2's OBJ reader resolves *negative* (relative) face indices wrongly when
a file has several groups (McGuire's CornellBox-Original.obj comes out with every wall collapsed onto
the short box), and it raises a bare IndexError for out-of-range indices. This parser checks every index
(the message names the line), fans polygons into triangles (counts stay exact: a quad is 2 triangles),
and makes one vertex per distinct (v, vt, vn) triple used by each material.

MTL mapping: Kd -> base_color (clamped to 1), map_Kd -> base_color_texture (sRGB -> linear; a missing
image warns and falls back to Kd), Ke -> emission (W/(m^2 sr)), d -> opacity, Tr -> opacity = 1 - Tr,
Pr / Pm (PBR extension) -> roughness / metalness, else Ns -> roughness = (2 / (Ns + 2))^(1/4)
(Blinn-Phong exponent -> Beckmann alpha = sqrt(2 / (Ns + 2)), perceptual roughness = sqrt(alpha)).
OBJ texture coordinates have v = 0 at the bottom of the image, like ours: kept as they are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import SceneError
from ..material import Material
from ..mesh import Mesh
from ..scene import Scene
from .common import clamp_color, fail, read_texture, warn

DEFAULT_MATERIAL = "default"  # faces before any 'usemtl'


def parse_obj(path: Path, text: str) -> dict:
    """Parse OBJ text: {'v': (N,3), 'vt': (T,2), 'vn': (K,3), 'mtllibs': [...], 'groups': {material
    name: [triangle of 3 corners (v, vt, vn), 0-based, -1 = absent]}}. Face indices are 1-based;
    negative ones count back from the last element defined so far."""
    v, vt, vn = [], [], []
    mtllibs: list[str] = []
    groups: dict[str, list] = {}
    cur = groups.setdefault(DEFAULT_MATERIAL, [])
    for lineno, line in enumerate(text.splitlines(), 1):
        toks = line.split("#", 1)[0].split()
        if not toks:
            continue
        tag = toks[0]
        try:
            if tag == "v":
                if len(toks) < 4:
                    raise fail(path, f"line {lineno}: a vertex needs 3 coordinates")
                v.append((float(toks[1]), float(toks[2]), float(toks[3])))
            elif tag == "vt":
                vt.append((float(toks[1]), float(toks[2]) if len(toks) > 2 else 0.0))
            elif tag == "vn":
                vn.append((float(toks[1]), float(toks[2]), float(toks[3])))
            elif tag == "mtllib":
                mtllibs.append(" ".join(toks[1:]))
            elif tag == "usemtl":
                cur = groups.setdefault(" ".join(toks[1:]) or DEFAULT_MATERIAL, [])
            elif tag == "f":
                if len(toks) < 4:
                    raise fail(path, f"line {lineno}: a face needs at least 3 vertices, got {len(toks) - 1}")
                corners = [_corner(path, lineno, t, len(v), len(vt), len(vn)) for t in toks[1:]]
                for k in range(1, len(corners) - 1):  # fan (0, k, k+1): keeps the winding
                    cur.append((corners[0], corners[k], corners[k + 1]))
        except SceneError:
            raise
        except (ValueError, IndexError):
            raise fail(path, f"line {lineno}: cannot parse {line.strip()[:60]!r}") from None
    return {
        "v": np.asarray(v, np.float64).reshape(-1, 3),
        "vt": np.asarray(vt, np.float64).reshape(-1, 2),
        "vn": np.asarray(vn, np.float64).reshape(-1, 3),
        "mtllibs": mtllibs,
        "groups": {k: g for k, g in groups.items() if g},
    }


def _corner(path, lineno, token: str, nv: int, nvt: int, nvn: int) -> tuple[int, int, int]:
    parts = token.split("/")
    out = []
    for kind, ref, count in (
        ("vertex", parts[0], nv),
        ("texture coordinate", parts[1] if len(parts) > 1 else "", nvt),
        ("normal", parts[2] if len(parts) > 2 else "", nvn),
    ):
        plural = "vertices" if kind == "vertex" else kind + "s"
        if ref == "":
            if kind == "vertex":
                raise fail(path, f"line {lineno}: face corner {token!r} has no vertex index")
            out.append(-1)
            continue
        try:
            k = int(ref)
        except ValueError:
            raise fail(path, f"line {lineno}: bad face index {token!r}") from None
        j = k - 1 if k > 0 else count + k
        if k == 0 or not (0 <= j < count):
            raise fail(
                path, f"line {lineno}: face refers to {kind} {k}, but there are {count} {plural} so far"
            )
        out.append(j)
    return (out[0], out[1], out[2])


def parse_mtl(path: Path) -> dict[str, dict]:
    """name -> {'Kd': (r, g, b), 'Ke': ..., 'd': float, 'Tr': float, 'map_Kd': str, 'Ns', 'Pr', 'Pm'}."""
    out: dict[str, dict] = {}
    cur = None
    for lineno, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        toks = line.split("#", 1)[0].split()
        if not toks:
            continue
        key = toks[0]
        if key == "newmtl":
            cur = out.setdefault(" ".join(toks[1:]) or f"material{len(out)}", {})
            continue
        if cur is None:
            continue
        try:
            if key in ("Kd", "Ke", "Ka", "Ks"):
                vals = [float(x) for x in toks[1:4]]
                if vals:
                    cur[key] = tuple(vals * 3)[:3] if len(vals) == 1 else tuple((vals + vals[-1:] * 2)[:3])
            elif key in ("d", "Tr", "Ns", "Pr", "Pm", "Ni"):
                cur[key] = float(toks[-1])
            elif key == "map_Kd" and len(toks) > 1:
                cur[key] = toks[-1]  # options (-s, -o, ...) come before the file name
        except ValueError:
            warn(path, f"line {lineno}: could not parse {line.strip()[:60]!r}; ignored")
    return out


def _material(name: str, spec: dict, mtl_dir: Path, obj_path: Path, cache: dict) -> Material:
    if name in cache:
        return cache[name]
    tex = None
    if "map_Kd" in spec:
        tp = mtl_dir / spec["map_Kd"].replace("\\", "/")
        if tp.is_file():
            try:
                tex = read_texture(tp)
            except Exception as e:  # noqa: BLE001 - unreadable texture: fall back to Kd
                warn(obj_path, f"material {name!r}: texture {tp} unreadable ({e}); using Kd")
        else:
            warn(obj_path, f"material {name!r}: texture file {tp} not found; using Kd")
    opacity = spec["d"] if "d" in spec else (1.0 - spec["Tr"] if "Tr" in spec else 1.0)
    if "Pr" in spec:
        rough = spec["Pr"]
    elif "Ns" in spec:
        rough = (2.0 / (max(spec["Ns"], 0.0) + 2.0)) ** 0.25
    else:
        rough = 1.0
    emission = np.maximum(np.nan_to_num(np.asarray(spec.get("Ke", (0, 0, 0)), np.float64)), 0.0)
    m = Material(
        name=name,
        base_color=clamp_color(spec.get("Kd", (0.8, 0.8, 0.8))),
        base_color_texture=tex,
        emission=emission,
        roughness=float(np.clip(np.nan_to_num(rough), 0, 1)),
        metalness=float(np.clip(np.nan_to_num(spec.get("Pm", 0.0)), 0, 1)),
        opacity=float(np.clip(np.nan_to_num(opacity, nan=1.0), 0, 1)),
        double_sided=True,
        extra={"mtl": dict(spec)},
    )
    cache[name] = m
    return m


def load_obj(path: Path) -> Scene:
    path = Path(path)
    obj = parse_obj(path, path.read_bytes().decode("utf-8", errors="replace"))
    if not obj["groups"]:
        raise fail(path, "OBJ has no faces")
    mtl: dict[str, dict] = {}
    mtl_dir = path.parent
    for lib in obj["mtllibs"]:
        p = path.parent / lib.replace("\\", "/")
        if p.is_file():
            mtl.update(parse_mtl(p))
            mtl_dir = p.parent
        else:
            warn(path, f"material library {lib!r} not found; default materials used")
    scene = Scene(path.stem)
    cache: dict = {}
    for mat_name, tris in obj["groups"].items():
        corners = np.asarray(tris, np.int64).reshape(-1, 3)  # (3 M, [v, vt, vn])
        keys, inverse = np.unique(corners, axis=0, return_inverse=True)  # one vertex per distinct triple
        faces = inverse.reshape(-1, 3)
        verts = obj["v"][keys[:, 0]]
        uvs = obj["vt"][keys[:, 1]] if np.all(keys[:, 1] >= 0) else None
        normals = obj["vn"][keys[:, 2]] if np.all(keys[:, 2] >= 0) else None
        if normals is not None:  # OBJ normals need not be unit length
            ln = np.linalg.norm(normals, axis=1, keepdims=True)
            normals = np.where(ln > 0, normals / np.where(ln > 0, ln, 1.0), 0.0)
        spec = mtl.get(mat_name)
        if spec is None and mat_name != DEFAULT_MATERIAL:
            warn(path, f"material {mat_name!r} is not defined in any MTL; default used")
        mat = _material(mat_name, spec or {}, mtl_dir, path, cache)
        scene.add(Mesh(verts, faces, material=mat, normals=normals, uvs=uvs, name=mat_name))
    return scene
