"""PLY loader (binary little/big-endian and ascii) via trimesh with ``process=False``.

One :class:`Mesh`. Per-vertex normals (nx ny nz) and texture coordinates (u v / s t / texture_u
texture_v; v = 0 at the image bottom, as ours) are kept. Vertex colours, if present, become the
material's base colour as their mean (8-bit colours are sRGB-decoded first, float colours taken as
linear): the GI is per-material, so a per-vertex colour is reduced to the average albedo.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..material import Material
from ..mesh import Mesh
from ..scene import Scene
from ..texture import srgb_to_linear
from .common import clamp_color, fail

UV_NAMES = (("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))


def read_ply(path: Path) -> dict:
    """{'vertices', 'faces', 'normals' or None, 'uvs' or None, 'color' (linear mean RGB) or None}."""
    import trimesh

    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head[:3] != b"ply":
        raise fail(path, "not a PLY file (it must start with 'ply')")
    m = trimesh.load(str(path), file_type="ply", process=False, force="mesh")
    if not hasattr(m, "faces"):
        raise fail(path, "PLY has no triangle faces (a point cloud?)")
    verts = np.asarray(m.vertices, np.float64)
    faces = np.asarray(m.faces, np.int64).reshape(-1, 3)
    raw = (m.metadata or {}).get("_ply_raw", {}) if hasattr(m, "metadata") else {}
    vdata = raw.get("vertex", {}).get("data") if isinstance(raw.get("vertex"), dict) else None
    cols = _columns(vdata)  # property name -> (N,) array; ascii and binary PLYs differ in layout
    normals = uvs = color = None
    if cols and all(len(c) == len(verts) for c in cols.values()):
        if {"nx", "ny", "nz"} <= cols.keys():
            normals = np.column_stack([cols["nx"], cols["ny"], cols["nz"]]).astype(np.float64)
        for un, vn in UV_NAMES:
            if un in cols and vn in cols:
                uvs = np.column_stack([cols[un], cols[vn]]).astype(np.float64)
                break
        if {"red", "green", "blue"} <= cols.keys():
            rgb = np.column_stack([cols["red"], cols["green"], cols["blue"]])
            if np.issubdtype(rgb.dtype, np.integer):
                scale = 65535.0 if rgb.dtype.itemsize == 2 else 255.0
                lin = srgb_to_linear(np.clip(rgb / scale, 0, 1))
            else:
                lin = rgb.astype(np.float64)
            color = clamp_color(np.nanmean(lin, axis=0)) if len(lin) else None
    if normals is not None and not np.all(np.isfinite(normals)):
        normals = None
    if uvs is not None and not np.all(np.isfinite(uvs)):
        uvs = None
    return {"vertices": verts, "faces": faces, "normals": normals, "uvs": uvs, "color": color}


def _columns(vdata) -> dict[str, np.ndarray]:
    if vdata is None:
        return {}
    if isinstance(vdata, dict):  # ascii: name -> (N, 1) arrays
        return {
            k: np.asarray(v).reshape(-1)
            for k, v in vdata.items()
            if np.asarray(v).ndim <= 2 and np.asarray(v).size == len(np.asarray(v))
        }
    names = getattr(getattr(vdata, "dtype", None), "names", None) or ()
    return {k: np.asarray(vdata[k]).reshape(-1) for k in names if np.asarray(vdata[k]).ndim == 1}


def load_ply(path: Path) -> Scene:
    path = Path(path)
    d = read_ply(path)
    if len(d["faces"]) == 0:
        raise fail(path, "PLY has no faces")
    scene = Scene(path.stem)
    mat = Material(
        name=path.stem,
        base_color=d["color"] if d["color"] is not None else (0.8, 0.8, 0.8),
        extra={"vertex_colors": d["color"] is not None},
    )
    scene.add(
        Mesh(d["vertices"], d["faces"], material=mat, normals=d["normals"], uvs=d["uvs"], name=path.stem)
    )
    return scene
