"""glTF 2.0 loader (.gltf with external / data-URI buffers, and binary .glb).

Parsed straight from the JSON (the spec is small and this keeps every default explicit); accessors are
decoded with NumPy (byteStride, normalized integers, sparse accessors).

Mapping to clipgi:
- One :class:`Mesh` per primitive (triangles, strips and fans; points and lines are skipped with a
  warning). A glTF mesh referenced by several nodes becomes one Mesh per primitive at the first node
  plus an :class:`Instance` per further node. ``Mesh.transform`` = the node's world matrix.
- Texture coordinates: glTF uv (0, 0) is the top-left of the image, our Texture has v = 0 at the
  bottom, so v' = 1 - v.
- Materials: baseColorFactor (linear) x baseColorTexture (sRGB -> linear), metallicFactor,
  roughnessFactor (glTF perceptual roughness, kept as is), emissiveFactor x
  KHR_materials_emissive_strength, alphaMode MASK -> alpha_cutoff (default 0.5), BLEND -> opacity =
  baseColorFactor alpha, doubleSided. A primitive without a material gets clipgi's default grey
  dielectric (the spec's default is metallic = 1, which would be black to a diffuse GI; recorded as
  ``material.extra["gltf_default_material"] = True``).
- KHR_lights_punctual. glTF lights shine along the node's local -Z. Photometric units are carried
  1:1 into our radiometric ones: **candela is used as W/sr and lux as W/m^2** (no 683 lm/W factor), so
  a point light of intensity 5 cd becomes ``PointLight(intensity=5 * color)`` (W/sr) and a
  directional light of 3 lux becomes ``Sun(direction=toward the light, irradiance=3 * color)`` (W/m^2).
  directional -> scene.sun (direction = -(world forward), the brightest if several), point ->
  PointLight, spot -> SpotLight (cone angles converted from radians to degrees).
- The first perspective camera node -> scene.camera (yfov is vertical, as ours; height 720 and width
  from aspectRatio when given, else 1280x720).
- Window and indoor volumes (clipgi.scene.volumes): a node whose ``extras`` hold ``{"clipgi": "window"}`` /
  ``{"clipgi": "indoor"}``, or whose name starts with ``window`` / ``indoor`` (any case) not followed by a
  letter ("Window", "window.001", "INDOOR_hall"; not "windowsill", "windows"), becomes the convex hull of its
  mesh's world-space vertices (their bounding box beyond MAX_HULL_POINTS distinct vertices) and is not drawn.
"""

from __future__ import annotations

import base64
import json
import math
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ..camera import MAX_SIDE as CAMERA_MAX_SIDE
from ..camera import Camera
from ..lights import PointLight, SpotLight, Sun
from ..material import Material
from ..mesh import Mesh
from ..scene import Scene
from ..volumes import MAX_HULL_POINTS, VOLUME_KINDS, box_volume, hull_volume
from .common import fail, is_mirror, luminance, read_texture, texture_from_bytes, unit, warn

GLB_MAGIC = 0x46546C67  # b"glTF" little-endian
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
COMPONENT_DTYPES = {
    5120: np.int8,
    5121: np.uint8,
    5122: np.int16,
    5123: np.uint16,
    5125: np.uint32,
    5126: np.float32,
}
TYPE_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
MODE_TRIANGLES, MODE_STRIP, MODE_FAN = 4, 5, 6
MAX_NODE_DEPTH = 256
MAX_ACCESSOR_VALUES = 1 << 28  # guards absurd counts in corrupt files
MAX_ZERO_ACCESSOR_VALUES = 1 << 24  # a bufferView-less accessor is zeros: 64 MiB of float32 at most
DEFAULT_CAMERA_HEIGHT = 720


def _obj(path, value, what: str) -> dict:
    """A JSON object of the document ({} when absent); SceneError naming it when it is something else."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise fail(path, f"{what} must be an object, got {type(value).__name__}")
    return value


def _list(path, value, what: str) -> list:
    """A JSON array of the document ([] when absent)."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise fail(path, f"{what} must be an array, got {type(value).__name__}")
    return value


def _num(path, value, what: str, default: float) -> float:
    """A finite JSON number (``default`` when absent)."""
    if value is None:
        return float(default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(path, f"{what} must be a finite number, got {value!r}")
    return float(value)


def _vec(path, value, what: str, n: int, default) -> np.ndarray:
    """n finite JSON numbers (``default`` when absent) as float64."""
    v = _list(path, default if value is None else value, what)
    if len(v) != n or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise fail(path, f"{what} must be {n} numbers, got {v!r:.80}")
    a = np.asarray(v, np.float64)
    if not np.all(np.isfinite(a)):
        raise fail(path, f"{what} must be finite, got {v!r:.80}")
    return a


def _count(path, value, what: str) -> int:
    """A required non-negative integer of the document (byte lengths, offsets, counts); SceneError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0 \
            or value != int(value):
        raise fail(path, f"{what} must be a non-negative integer, got {value!r}")
    return int(value)


# -- container ------------------------------------------------------------------------------------
def read_glb(path: Path, data: bytes) -> tuple[dict, bytes | None]:
    """Split a GLB into (JSON document, BIN chunk or None). Header: magic, version 2, total length;
    then chunks (length u32, type u32, payload padded to 4 bytes)."""
    if len(data) < 12:
        raise fail(path, f"truncated GLB: {len(data)} bytes, the header alone is 12")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC:
        raise fail(path, "not a GLB file (bad magic; expected 'glTF')")
    if version != 2:
        raise fail(path, f"GLB version {version} is not supported (only glTF 2.0)")
    if length > len(data):
        raise fail(path, f"truncated GLB: header says {length} bytes, file has {len(data)}")
    doc, binary, pos = None, None, 12
    while pos + 8 <= length:
        clen, ctype = struct.unpack_from("<II", data, pos)
        pos += 8
        if pos + clen > length:
            raise fail(
                path, f"truncated GLB: chunk at byte {pos - 8} needs {clen} bytes, {length - pos} left"
            )
        chunk = data[pos : pos + clen]
        pos += clen
        if ctype == CHUNK_JSON and doc is None:
            doc = _parse_json(path, chunk)
        elif ctype == CHUNK_BIN and binary is None:
            binary = chunk
    if doc is None:
        raise fail(path, "GLB has no JSON chunk")
    return doc, binary


def _parse_json(path, raw: bytes) -> dict:
    try:
        doc = json.loads(raw.decode("utf-8").lstrip("\ufeff"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise fail(path, f"invalid glTF JSON: {e}") from None
    if not isinstance(doc, dict):
        raise fail(path, "glTF JSON must be an object")
    asset = doc.get("asset")
    if not isinstance(asset, dict):  # required by the spec: without it this is not a glTF file
        raise fail(path, "not a glTF 2.0 file: the required 'asset' object is missing "
                         "(a glTF needs at least {\"asset\": {\"version\": \"2.0\"}})")
    ver = asset.get("version")
    if not isinstance(ver, str):
        raise fail(path, "glTF 'asset' has no 'version' string (it must be \"2.0\")")
    if not ver.startswith("2"):
        raise fail(path, f"glTF version {ver} is not supported (only 2.0)")
    return doc


class _Doc:
    """The parsed document plus lazily decoded buffers, accessors and textures."""

    def __init__(self, path: Path, doc: dict, binary: bytes | None):
        self.path, self.doc, self.binary = path, doc, binary
        self._buffers: dict[int, bytes] = {}
        self._textures: dict[int, object] = {}

    def items(self, key: str) -> list:
        v = self.doc.get(key, [])
        if not isinstance(v, list):
            raise fail(self.path, f"'{key}' must be a list")
        return v

    def item(self, key: str, index) -> dict:
        arr = self.items(key)
        if not isinstance(index, int) or isinstance(index, bool) or not (0 <= index < len(arr)):
            raise fail(self.path, f"{key} index {index!r} out of range (there are {len(arr)})")
        v = arr[index]
        if not isinstance(v, dict):
            raise fail(self.path, f"{key}[{index}] must be an object")
        return v

    def buffer(self, i: int) -> bytes:
        b = self.item("buffers", i)  # first: checks that i is an index
        if i in self._buffers:
            return self._buffers[i]
        uri = b.get("uri")
        if uri is None:
            if i != 0 or self.binary is None:
                raise fail(self.path, f"buffer {i} has no uri and there is no GLB binary chunk")
            data = self.binary
        else:
            data = self._read_uri(uri, f"buffer {i}")
        n = _count(self.path, b.get("byteLength"), f"buffer {i} byteLength")
        if len(data) < n:
            raise fail(self.path, f"buffer {i} is truncated: byteLength {n}, {len(data)} bytes present")
        if len(data) > n:  # padding (a GLB chunk is padded to 4 bytes): views must lie within byteLength
            data = data[:n]
        self._buffers[i] = data
        return data

    def _read_uri(self, uri: str, what: str) -> bytes:
        if not isinstance(uri, str):
            raise fail(self.path, f"{what}: uri must be a string")
        if uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            try:
                return (
                    base64.b64decode(payload, validate=False)
                    if head.endswith(";base64")
                    else unquote(payload).encode("latin-1")
                )
            except (ValueError, UnicodeEncodeError) as e:
                raise fail(self.path, f"{what}: bad data URI ({e})") from None
        p = self.path.parent / unquote(uri)
        if not p.is_file():
            raise fail(self.path, f"{what}: file {uri!r} not found next to the glTF")
        return p.read_bytes()

    def buffer_view(self, i: int) -> tuple[bytes, int, int, int | None]:
        bv = self.item("bufferViews", i)
        data = self.buffer(bv.get("buffer"))
        off = _count(self.path, bv.get("byteOffset", 0), f"bufferView {i} byteOffset")
        n = _count(self.path, bv.get("byteLength"), f"bufferView {i} byteLength")
        if off + n > len(data):
            raise fail(
                self.path,
                f"bufferView {i} (offset {off}, length {n}) lies outside its buffer of {len(data)} bytes",
            )
        stride = bv.get("byteStride")
        if stride is not None:
            stride = _count(self.path, stride, f"bufferView {i} byteStride")
        return data, off, n, (stride if stride else None)

    def accessor(self, i: int) -> np.ndarray:
        """Decode accessor i into an (count, components) array (float32 for normalized ints)."""
        a = self.item("accessors", i)
        ctype, atype = a.get("componentType"), a.get("type")
        if not isinstance(ctype, int) or not isinstance(atype, str) or ctype not in COMPONENT_DTYPES \
                or atype not in TYPE_SIZES:
            raise fail(self.path, f"accessor {i}: unsupported componentType {ctype!r} / type {atype!r}")
        dt = np.dtype(COMPONENT_DTYPES[ctype]).newbyteorder("<")
        k, count = TYPE_SIZES[atype], _count(self.path, a.get("count"), f"accessor {i} count")
        if count * k > MAX_ACCESSOR_VALUES:
            raise fail(self.path, f"accessor {i}: count {count} is negative or absurdly large")
        elem = dt.itemsize * k
        if "bufferView" in a:
            data, off, n, stride = self.buffer_view(a["bufferView"])
            rel = _count(self.path, a.get("byteOffset", 0), f"accessor {i} byteOffset")  # inside its bufferView
            off += rel
            stride = stride or elem
            need = (count - 1) * stride + elem if count else 0
            if rel + need > n:
                raise fail(self.path, f"accessor {i} ({count} x {atype}) runs past the end of its bufferView")
            if stride == elem:
                out = np.frombuffer(data, dtype=dt, count=count * k, offset=off).reshape(count, k)
            else:
                rows = np.frombuffer(data, dtype=np.uint8, count=need, offset=off)
                # a strided view of the bytes, copied: count x elem bytes (an index array would be 8x that)
                out = np.lib.stride_tricks.as_strided(rows, (count, elem), (stride, 1)).copy().view(dt).reshape(count, k)
            out = out.copy()
        else:  # zeros (a sparse accessor's base): no data bounds its size, so MAX_ZERO_ACCESSOR_VALUES does
            if count * k > MAX_ZERO_ACCESSOR_VALUES:
                raise fail(self.path, f"accessor {i}: {count} x {atype} without a bufferView is more than "
                                      f"{MAX_ZERO_ACCESSOR_VALUES} zeros")
            out = np.zeros((count, k), dt)
        sparse = a.get("sparse")
        if sparse is not None:
            out = self._apply_sparse(i, out, _obj(self.path, sparse, f"accessor {i} sparse"), dt, k)
        if a.get("normalized") and dt.kind in "iu":
            info = np.iinfo(dt)
            out = np.maximum(out.astype(np.float32) / info.max, -1.0)
        return out

    def _apply_sparse(self, i, out, sparse, dt, k):
        n = _count(self.path, sparse.get("count"), f"accessor {i} sparse count")
        if n > len(out):
            raise fail(self.path, f"accessor {i}: sparse count {n} exceeds the accessor's count {len(out)}")
        ind = _obj(self.path, sparse.get("indices"), f"accessor {i} sparse indices")
        val = _obj(self.path, sparse.get("values"), f"accessor {i} sparse values")
        if ind.get("componentType") not in (5121, 5123, 5125):
            raise fail(self.path, f"accessor {i}: sparse indices componentType {ind.get('componentType')!r} "
                                  "must be 5121, 5123 or 5125")
        idt = np.dtype(COMPONENT_DTYPES[ind["componentType"]]).newbyteorder("<")
        d, off, ln, _ = self.buffer_view(ind.get("bufferView"))
        rel = _count(self.path, ind.get("byteOffset", 0), f"accessor {i} sparse indices byteOffset")
        off += rel
        if n < 0 or rel < 0 or rel + n * idt.itemsize > ln:
            raise fail(self.path, f"accessor {i}: sparse indices run past their bufferView")
        idx = np.frombuffer(d, dtype=idt, count=n, offset=off).astype(np.int64)
        d, off, ln, _ = self.buffer_view(val.get("bufferView"))
        rel = _count(self.path, val.get("byteOffset", 0), f"accessor {i} sparse values byteOffset")
        off += rel
        if rel < 0 or rel + n * k * dt.itemsize > ln:
            raise fail(self.path, f"accessor {i}: sparse values run past their bufferView")
        vals = np.frombuffer(d, dtype=dt, count=n * k, offset=off).reshape(n, k)
        if n and (idx.min() < 0 or idx.max() >= len(out)):
            raise fail(self.path, f"accessor {i}: sparse index out of range")
        out[idx] = vals
        return out

    def texture(self, tex_index: int):
        t = self.item("textures", tex_index)  # first: checks that tex_index is an index
        if tex_index in self._textures:
            return self._textures[tex_index]
        src = t.get("source")
        if src is None:  # e.g. only an extension image (KHR_texture_basisu / EXT_texture_webp)
            ext = _obj(self.path, t.get("extensions"), f"texture {tex_index} extensions")
            src = next((v.get("source") for v in ext.values() if isinstance(v, dict) and "source" in v), None)
        tex = None
        if src is not None:
            img = self.item("images", src)
            try:
                if "bufferView" in img:
                    data, off, n, _ = self.buffer_view(img["bufferView"])
                    tex = texture_from_bytes(data[off : off + n], f"{self.path}#image{src}")
                elif "uri" in img:
                    uri = img["uri"]
                    if isinstance(uri, str) and not uri.startswith("data:"):
                        p = self.path.parent / unquote(uri)
                        if not p.is_file():
                            raise FileNotFoundError(uri)
                        tex = read_texture(p)
                    else:
                        tex = texture_from_bytes(
                            self._read_uri(uri, f"image {src}"), f"{self.path}#image{src}"
                        )
            except Exception as e:  # noqa: BLE001 - a missing/broken texture falls back to the factor
                warn(
                    self.path,
                    f"image {src} could not be read ({type(e).__name__}: {e}); using the base colour",
                )
                tex = None
        self._textures[tex_index] = tex
        return tex


# -- transforms ------------------------------------------------------------------------------------
def quat_to_matrix(q) -> np.ndarray:
    """3x3 rotation from a glTF quaternion (x, y, z, w), normalized first."""
    x, y, z, w = unit(np.asarray(q, np.float64))
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def node_local_matrix(path, node: dict) -> np.ndarray:
    """parent_from_node: 'matrix' (column-major 16) or T * R * S."""
    what = f"node {str(node.get('name', ''))!r:.60}"
    if "matrix" in node:
        return _vec(path, node["matrix"], f"{what}: matrix", 16, None).reshape(4, 4).T  # column-major
    m = np.eye(4)
    t = _vec(path, node.get("translation"), f"{what}: translation", 3, [0, 0, 0])
    r = _vec(path, node.get("rotation"), f"{what}: rotation", 4, [0, 0, 0, 1])
    s = _vec(path, node.get("scale"), f"{what}: scale", 3, [1, 1, 1])
    m[:3, :3] = quat_to_matrix(r) * s[None, :]
    m[:3, 3] = t
    return m


# -- primitives ------------------------------------------------------------------------------------
def _triangles(path, mode: int, idx: np.ndarray, name: str) -> np.ndarray | None:
    if mode == MODE_TRIANGLES:
        n = len(idx) // 3 * 3
        return idx[:n].reshape(-1, 3)
    if mode == MODE_STRIP:  # triangle i = (i, i+1, i+2), odd ones flipped to keep the winding
        if len(idx) < 3:
            return np.zeros((0, 3), np.int64)
        i = np.arange(len(idx) - 2)
        tri = np.stack([idx[i], idx[i + 1], idx[i + 2]], 1)
        odd = (i % 2) == 1
        tri[odd] = tri[odd][:, [1, 0, 2]]
        return tri
    if mode == MODE_FAN:
        if len(idx) < 3:
            return np.zeros((0, 3), np.int64)
        i = np.arange(1, len(idx) - 1)
        return np.stack([np.full_like(i, idx[0]), idx[i], idx[i + 1]], 1)
    warn(path, f"mesh {name!r}: primitive mode {mode} (points/lines) skipped")
    return None


def _material(d: _Doc, index, cache: dict) -> Material:
    if index is not None:
        d.item("materials", index)  # first: checks that index is an index
    if index in cache:
        return cache[index]
    if index is None:
        m = Material(
            name="gltf-default",
            base_color=(0.8, 0.8, 0.8),
            metalness=0.0,
            roughness=1.0,
            extra={"gltf_default_material": True},
        )
        cache[index] = m
        return m
    g = d.item("materials", index)
    name = str(g.get("name", f"material{index}"))
    what = f"material {name!r:.60}"
    pbr = _obj(d.path, g.get("pbrMetallicRoughness"), f"{what}: pbrMetallicRoughness")
    factor = _vec(d.path, pbr.get("baseColorFactor"), f"{what}: baseColorFactor", 4, [1, 1, 1, 1])
    tex = None
    bct = _obj(d.path, pbr.get("baseColorTexture"), f"{what}: baseColorTexture")
    if "index" in bct:
        tex = d.texture(bct["index"])
        if bct.get("texCoord", 0) != 0:
            warn(
                d.path,
                f"material {name!r}: baseColorTexture uses TEXCOORD_{bct.get('texCoord')}; "
                "only TEXCOORD_0 is read",
            )
        if "KHR_texture_transform" in _obj(d.path, bct.get("extensions"), f"{what}: baseColorTexture extensions"):
            warn(d.path, f"material {name!r}: KHR_texture_transform is ignored")
    ext = _obj(d.path, g.get("extensions"), f"{what}: extensions")
    strength_ext = _obj(d.path, ext.get("KHR_materials_emissive_strength"), f"{what}: KHR_materials_emissive_strength")
    strength = _num(d.path, strength_ext.get("emissiveStrength"), f"{what}: emissiveStrength", 1.0)
    emission = _vec(d.path, g.get("emissiveFactor"), f"{what}: emissiveFactor", 3, [0, 0, 0]) * strength
    if not np.all(np.isfinite(emission)):
        raise fail(d.path, f"{what}: emissiveFactor x emissiveStrength is not finite")
    mode = g.get("alphaMode", "OPAQUE")
    opacity, cutoff = 1.0, None
    if mode == "MASK":
        cutoff = float(np.clip(_num(d.path, g.get("alphaCutoff"), f"{what}: alphaCutoff", 0.5), 0.0, 1.0))
    elif mode == "BLEND":
        opacity = float(np.clip(factor[3], 0.0, 1.0))
    elif mode != "OPAQUE":
        warn(d.path, f"material {name!r}: unknown alphaMode {mode!r}, treated as OPAQUE")
    try:
        m = Material(
            name=name,
            base_color=np.clip(factor[:3], 0.0, 1.0),
            base_color_texture=tex,
            emission=np.maximum(emission, 0.0),
            roughness=float(np.clip(_num(d.path, pbr.get("roughnessFactor"), f"{what}: roughnessFactor", 1.0), 0, 1)),
            metalness=float(np.clip(_num(d.path, pbr.get("metallicFactor"), f"{what}: metallicFactor", 1.0), 0, 1)),
            opacity=opacity,
            alpha_cutoff=cutoff,
            double_sided=bool(g.get("doubleSided", False)),
            extra={"gltf_alpha_mode": mode, "base_color_alpha": float(factor[3])},
        )
    except (TypeError, ValueError) as e:
        raise fail(d.path, f"material {name!r}: {e}") from None
    cache[index] = m
    return m


def _primitive_meshes(d: _Doc, mesh_index: int, mat_cache: dict) -> list[Mesh]:
    gm = d.item("meshes", mesh_index)
    mname = str(gm.get("name", f"mesh{mesh_index}"))
    out = []
    prims = _list(d.path, gm.get("primitives"), f"mesh {mname!r:.60}: primitives")
    for k, prim in enumerate(prims):
        if not isinstance(prim, dict):
            raise fail(d.path, f"mesh {mname!r}: primitive {k} must be an object")
        attrs = _obj(d.path, prim.get("attributes"), f"mesh {mname!r:.60}: primitive {k} attributes")
        if "POSITION" not in attrs:
            warn(d.path, f"mesh {mname!r} primitive {k} has no POSITION; skipped")
            continue
        name = mname if len(prims) == 1 else f"{mname}.{k}"
        pos = d.accessor(attrs["POSITION"]).astype(np.float32)
        if pos.shape[1] != 3:
            raise fail(d.path, f"mesh {name!r}: POSITION must be VEC3")
        if "indices" in prim:
            idx = d.accessor(prim["indices"]).reshape(-1).astype(np.int64)
        else:
            idx = np.arange(len(pos), dtype=np.int64)
        mode = prim.get("mode", MODE_TRIANGLES)
        if mode not in range(7) or isinstance(mode, bool):
            raise fail(d.path, f"mesh {name!r}: primitive mode must be 0-6, got {mode!r}")
        faces = _triangles(d.path, mode, idx, name)
        if faces is None:
            continue
        if len(faces) and (faces.min() < 0 or faces.max() >= len(pos)):
            bad = int(faces.max()) if faces.max() >= len(pos) else int(faces.min())
            raise fail(d.path, f"mesh {name!r}: index {bad} out of range (there are {len(pos)} vertices)")
        if not np.all(np.isfinite(pos)):
            raise fail(d.path, f"mesh {name!r}: POSITION contains NaN or Inf")
        normals = uvs = None
        if "NORMAL" in attrs:
            n = d.accessor(attrs["NORMAL"]).astype(np.float32)
            if n.shape == pos.shape and np.all(np.isfinite(n)):
                normals = n
            else:
                warn(d.path, f"mesh {name!r}: NORMAL ignored (wrong shape or not finite)")
        if "TEXCOORD_0" in attrs:
            uv = d.accessor(attrs["TEXCOORD_0"]).astype(np.float32)
            if uv.shape == (len(pos), 2) and np.all(np.isfinite(uv)):
                uvs = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # glTF v=0 is the image top
            else:
                warn(d.path, f"mesh {name!r}: TEXCOORD_0 ignored (wrong shape or not finite)")
        mat = _material(d, prim.get("material"), mat_cache)
        out.append(Mesh(pos, faces, material=mat, normals=normals, uvs=uvs, name=name))
    return out


# -- lights and cameras ----------------------------------------------------------------------------
def _light(d: _Doc, scene: Scene, index, world: np.ndarray, suns: list):
    ext = _obj(d.path, d.doc.get("extensions"), "extensions")
    lights = _list(d.path, _obj(d.path, ext.get("KHR_lights_punctual"), "KHR_lights_punctual").get("lights"),
                   "KHR_lights_punctual lights")
    if not isinstance(index, int) or isinstance(index, bool) or not (0 <= index < len(lights)) \
            or not isinstance(lights[index], dict):
        raise fail(d.path, f"KHR_lights_punctual light index {index!r:.40} out of range")
    li = lights[index]
    what = f"light {index}"
    color = np.clip(_vec(d.path, li.get("color"), f"{what}: color", 3, [1, 1, 1]), 0.0, None)
    value = color * _num(d.path, li.get("intensity"), f"{what}: intensity", 1.0)  # cd -> W/sr, lux -> W/m^2 (1:1)
    if not np.all(np.isfinite(value)):
        raise fail(d.path, f"{what}: color x intensity is not finite")
    pos = world[:3, 3]
    forward = unit(world[:3, :3] @ np.array([0.0, 0.0, -1.0]))  # glTF lights shine along local -Z
    kind = li.get("type")
    rng = li.get("range")
    rng = _num(d.path, rng, f"{what}: range", 0.0) if rng is not None else None
    rng = rng if rng is not None and rng > 0 else None
    if kind == "directional":
        suns.append(Sun(direction=-forward, irradiance=value))
    elif kind == "point":
        scene.add(PointLight(pos, value, 0.0, rng))
    elif kind == "spot":
        spot = _obj(d.path, li.get("spot"), f"{what}: spot")
        inner = math.degrees(_num(d.path, spot.get("innerConeAngle"), f"{what}: innerConeAngle", 0.0))
        outer = math.degrees(_num(d.path, spot.get("outerConeAngle"), f"{what}: outerConeAngle", math.pi / 4))
        outer = min(max(outer, 0.0), 180.0)
        inner = min(max(inner, 0.0), outer)
        scene.add(SpotLight(pos, forward, value, min(inner, outer), outer, 0.0, rng))
    else:
        warn(d.path, f"light {index}: unknown type {kind!r} skipped")


def _camera(d: _Doc, index, world: np.ndarray) -> Camera | None:
    c = d.item("cameras", index)
    if c.get("type") != "perspective":
        warn(d.path, f"camera {index}: type {c.get('type')!r} is not supported (only perspective); skipped")
        return None
    p = _obj(d.path, c.get("perspective"), f"camera {index} perspective")
    yfov = math.degrees(_num(d.path, p.get("yfov"), f"camera {index} yfov", math.radians(60)))
    aspect = p.get("aspectRatio")
    aspect = _num(d.path, aspect, f"camera {index} aspectRatio", 1.0) if aspect is not None else None
    if aspect is not None and not aspect > 0:
        raise fail(d.path, f"camera {index} aspectRatio must be > 0, got {aspect:g}")
    h = DEFAULT_CAMERA_HEIGHT
    w = min(max(1, round(h * float(aspect))), CAMERA_MAX_SIDE) if aspect else 1280
    pos = world[:3, 3]
    fwd = unit(world[:3, :3] @ np.array([0.0, 0.0, -1.0]))
    up = unit(world[:3, :3] @ np.array([0.0, 1.0, 0.0]))
    near = _num(d.path, p.get("znear"), f"camera {index} znear", 0.05)
    far = _num(d.path, p.get("zfar"), f"camera {index} zfar", max(5000.0, near * 10))
    return Camera(pos, pos + fwd, up, yfov, w, h, near, far)


# -- window and indoor volumes ---------------------------------------------------------------------
def volume_kind(node: dict) -> str | None:
    """'window' / 'indoor' for a node marked as a volume (extras {"clipgi": kind}, or its name), else None."""
    extras = node.get("extras")
    if isinstance(extras, dict) and isinstance(extras.get("clipgi"), str):
        kind = extras["clipgi"].strip().lower()
        if kind in VOLUME_KINDS:
            return kind
    name = str(node.get("name", "")).lower()
    for kind in VOLUME_KINDS:
        if name.startswith(kind) and not name[len(kind):len(kind) + 1].isalpha():
            return kind
    return None


def _volume(d: _Doc, node: dict, kind: str, world: np.ndarray, mat_cache: dict):
    """The node's mesh as a volume: hull of its world-space vertices (their box when there are many)."""
    name = str(node.get("name", kind))
    v = [m.vertices[np.unique(m.faces)].astype(np.float64) for m in _primitive_meshes(d, node["mesh"], mat_cache)]
    v = np.concatenate(v) if v else np.zeros((0, 3))
    v = v @ world[:3, :3].T + world[:3, 3]
    try:
        if len(v) == 0:
            raise ValueError("its mesh has no vertices")
        extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
        distinct = len(np.unique(np.round(v / max(extent * 1e-6, 1e-12)), axis=0))
        if distinct > MAX_HULL_POINTS:
            return box_volume(kind, v.min(axis=0), v.max(axis=0), name)
        return hull_volume(kind, v, name, strict=False)
    except ValueError as e:
        raise fail(d.path, f"node {name!r} ({kind} volume): {e}") from None


# -- the loader ------------------------------------------------------------------------------------
def load_gltf(path: Path) -> Scene:
    """Load a .gltf or .glb file (see the module docstring for the mapping)."""
    path = Path(path)
    data = path.read_bytes()
    if path.suffix.lower() == ".glb" or data[:4] == b"glTF":
        doc, binary = read_glb(path, data)
    else:
        doc, binary = _parse_json(path, data), None
    d = _Doc(path, doc, binary)
    scene = Scene(path.stem)
    scenes = d.items("scenes")
    if scenes:
        si = doc.get("scene", 0)
        roots = _list(path, d.item("scenes", si).get("nodes"), f"scene {si} nodes")
    else:  # no scene: every node that is nobody's child is a root
        children = {c for n in d.items("nodes") if isinstance(n, dict)
                    for c in _list(path, n.get("children"), "node children") if isinstance(c, int)}
        roots = [i for i in range(len(d.items("nodes"))) if i not in children]
    placed: dict[int, list[int]] = {}  # glTF mesh index -> our mesh ids (one per primitive)
    mat_cache: dict = {}
    suns: list[Sun] = []
    camera = None
    stack = [(r, np.eye(4), 0) for r in reversed(list(roots))]
    visited = 0
    while stack:
        ni, parent, depth = stack.pop()
        visited += 1
        if depth > MAX_NODE_DEPTH or visited > 10 * max(1, len(d.items("nodes"))) + 10:
            raise fail(path, "node hierarchy is cyclic or too deep")
        node = d.item("nodes", ni)
        world = parent @ node_local_matrix(path, node)
        if not np.all(np.isfinite(world)):
            raise fail(path, f"node {ni} has a non-finite transform")
        kind = volume_kind(node)
        if kind is not None and "mesh" in node:  # a volume, not drawn
            scene.add(_volume(d, node, kind, world, mat_cache))
        elif "mesh" in node:
            mi = node["mesh"]
            d.item("meshes", mi)  # checks that mi is an index
            if mi in placed:
                for mid in placed[mi]:
                    scene.add_instance(mid, world)
            else:
                ids = []
                for m in _primitive_meshes(d, mi, mat_cache):
                    if is_mirror(world):  # glTF: a mirroring transform reverses the winding
                        m.faces = np.ascontiguousarray(m.faces[:, ::-1])
                    m.transform = world
                    ids.append(scene.add(m))
                placed[mi] = ids
        ext = _obj(path, node.get("extensions"), f"node {ni} extensions")
        if "KHR_lights_punctual" in ext:
            _light(d, scene, _obj(path, ext["KHR_lights_punctual"], f"node {ni} KHR_lights_punctual").get("light"),
                   world, suns)
        if "camera" in node and camera is None:
            camera = _camera(d, node["camera"], world)
        for c in reversed(_list(path, node.get("children"), f"node {ni} children")):
            stack.append((c, world, depth + 1))
    if suns:
        suns.sort(key=lambda s: -luminance(s.irradiance))
        if len(suns) > 1:
            warn(
                path, f"{len(suns)} directional lights; the brightest becomes the sun, the others are dropped"
            )
        scene.sun = suns[0]
    scene.camera = camera
    return scene
