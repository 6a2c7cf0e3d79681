"""Fuzz cases shared by tests/test_loaders_fuzz.py (short, hypothesis-driven) and tools/fuzz.py (long, seeded).

Two kinds of case, each run under a wall-clock limit and a memory bound (``run_case``):

- **files**: a valid seed file of each format (GLB, glTF, OBJ + MTL + PNG, ASCII and binary PLY, pbrt) mutated
  at the byte level (truncate, bit flips, inserted tokens, deleted / duplicated slices, changed digits), at the
  token level (a number of a text format replaced by NaN, Inf, -1, 1e30, 2^31, ...; lines deleted or
  repeated) or, for glTF / GLB, in its JSON (a value anywhere in the document replaced by another type or an
  extreme number, a key deleted, a list item repeated); then ``clipgi.load``. Allowed: a Scene whose bounds are
  finite, or a SceneError naming the file.
- **scenes**: a random *valid* scene built through the API (meshes, some degenerate, instances, a heightmap,
  point and spot lights, window and indoor volumes, sun, uniform or Hosek-Wilkie sky), then two frames of a
  tiny GI (teleport and a normal frame, a scene edit between), fed a g-buffer sampled on its triangles, and an
  ``irradiance`` query. Allowed: finite, non-negative irradiance, or a ValueError / SceneError from the API.

Everything else is a crash: another exception, a SceneError that wraps an unexpected internal error (the
loaders turn any parser exception into SceneError as a safety net; TypeError / IndexError / KeyError /
AttributeError / ... under it are bugs), non-finite output, a case over its time limit (``CaseTimeout``) or
one that allocates more than its memory bound (tracemalloc's peak, which sees NumPy's buffers).
"""

from __future__ import annotations

import base64
import json
import random
import signal
import struct
import tempfile
import time
import tracemalloc
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh  # noqa: F401 - the PLY loader's parser: imported here, not inside a case's limits (5 s, 25 s traced)

import clipgi
from clipgi import SceneError

TIME_LIMIT_S = 20.0  # per case: a hang is a crash (the slowest seeds load in well under a second)
MEMORY_LIMIT_BYTES = 512 * 2**20  # per case, tracemalloc peak: far above any seed, far below a runaway header
# exceptions a loader may legitimately hit in a corrupt file and wrap into its SceneError (a number that does not
# parse, a short read); any other exception under a SceneError is a bug when clipgi's own code raised it
EXPECTED_CAUSES = (ValueError, OSError, UnicodeError, EOFError, OverflowError, struct.error, RecursionError,
                   MemoryError, SyntaxError)
PACKAGE_DIR = str(Path(clipgi.__file__).resolve().parent)
GI_TINY = {"voxel_resolution": (8, 8, 8), "probe_resolution": (8, 8, 8), "voxel_cascades": 2, "probe_cascades": 2,
           "gbuffer_size": (8, 8), "feedback_pixels": 16, "queue_initial": 16, "queue_intersecting": 8,
           "queue_free": 4, "rays_intersecting": 64, "rays_free": 64, "background_probes_per_frame": 4,
           "background_voxel_slabs": 2, "refill_chunks_per_frame": 0}
TEXT_TOKENS = [b"nan", b"inf", b"-inf", b"-1", b"0", b"-0", b"1e30", b"-1e30", b"1e-30", b"2147483648",
               b"4294967296", b"999999999", b"0.5", b"3", b"x", b'""', b"[", b"]"]
BYTE_TOKENS = [b"[", b"]", b'"', b"-", b"1e308", b"nan", b"\n", b"0", b"{", b",", b"999999999", b"#", b"\0", b"\xff"]
JSON_VALUES = [-1, 0, 1, 3, 2**31, 2**53, 1e308, -1e308, 0.5, "x", "", None, True, [], {}, [0, 0, 0], {"a": 1}]


class CaseTimeout(BaseException):
    """A case ran past its time limit (a BaseException: a loader's ``except Exception`` must not wrap it)."""


@dataclass
class Outcome:
    kind: str  # "ok" | "rejected" (SceneError / ValueError) | "crash"
    detail: str = ""
    seconds: float = 0.0
    peak_bytes: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def crashed(self) -> bool:
        return self.kind == "crash"


# -- seeds ---------------------------------------------------------------------------------------------------
def _png_bytes(pixels) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(pixels, np.uint8)).save(buf, "PNG")
    return buf.getvalue()


def gltf_doc() -> tuple[dict, bytes]:
    from test_loaders import _gltf_doc

    return _gltf_doc()


def glb_bytes(doc: dict, blob: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob = blob + b"\0" * (-len(blob) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    return (struct.pack("<III", 0x46546C67, 2, total) + struct.pack("<II", len(js), 0x4E4F534A) + js
            + struct.pack("<II", len(blob), 0x004E4942) + blob)


def gltf_bytes(doc: dict, blob: bytes) -> bytes:
    doc = json.loads(json.dumps(doc))
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    return json.dumps(doc).encode()


def seeds() -> dict[str, bytes]:
    """One valid file per format (bytes); '.binply' is a binary PLY."""
    from test_loaders import TINY_PBRT

    doc, blob = gltf_doc()
    out = {".glb": glb_bytes(doc, blob), ".gltf": gltf_bytes(doc, blob)}
    out[".obj"] = (
        b"mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
        b"usemtl a\nf 1/1/1 2/2/1 3/3/1 4/3/1\nf -4 -3 -2\ng window_1\nv 0 0 2\nv 1 0 2\nv 0 1 2\nv 0 0 3\n"
        b"f 5 6 7\nf 5 6 8\nf 5 7 8\nf 6 7 8\n"
    )
    out[".ply"] = (
        b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        b"property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        b"element face 2\nproperty list uchar int vertex_indices\nend_header\n"
        b"0 0 0 255 0 0\n1 0 0 255 0 0\n1 1 0 0 0 255\n0 1 0 0 0 255\n3 0 1 2\n3 0 2 3\n"
    )
    verts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4")
    out[".binply"] = (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
        b"property float y\nproperty float z\nelement face 1\n"
        b"property list uchar int vertex_indices\nend_header\n"
        + verts.tobytes() + b"\x03" + np.array([0, 1, 2], "<i4").tobytes()
    )
    out[".pbrt"] = TINY_PBRT.encode()
    return out


def side_files() -> dict[str, bytes]:
    """Files next to the fuzzed one (the OBJ's material library and texture)."""
    return {"m.mtl": b"newmtl a\nKd 0.5 0.5 0.5\nmap_Kd t.png\nKe 1 1 1\n", "t.png": _png_bytes([[[10, 20, 30]]])}


# -- mutators (all driven by a random.Random, so hypothesis and tools/fuzz.py share them) ------------------------
def mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    """A few byte-level edits: truncate, flip a bit, insert a token, delete / duplicate a slice, change a digit."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not b:
            break
        op = rng.choice(["truncate", "flip", "insert", "delete", "dup", "digit"])
        i = rng.randrange(len(b))
        if op == "truncate":
            del b[i:]
        elif op == "flip":
            b[i] ^= 1 << rng.randrange(8)
        elif op == "insert":
            b[i:i] = rng.choice(BYTE_TOKENS)
        elif op == "delete":
            del b[i:i + rng.randint(1, 16)]
        elif op == "dup":
            b[i:i] = b[i:i + rng.randint(1, 64)]
        else:
            digits = [k for k, c in enumerate(b) if 48 <= c <= 57]
            if digits:
                b[rng.choice(digits)] = 48 + rng.randrange(10)
    return bytes(b)


def truncate(rng: random.Random, data: bytes) -> bytes:
    return data[:rng.randrange(len(data) + 1)]


def mutate_text(rng: random.Random, data: bytes) -> bytes:
    """Token-level edits of a text format: a number replaced by an extreme value, a token or line deleted or
    repeated, two lines swapped."""
    lines = data.split(b"\n")
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        k = rng.randrange(len(lines))
        op = rng.choice(["number", "number", "token", "del_line", "dup_line", "swap"])
        toks = lines[k].split(b" ")
        if op == "number":
            nums = [i for i, t in enumerate(toks) if t[:1].isdigit() or t[:1] == b"-"]
            if nums:
                toks[rng.choice(nums)] = rng.choice(TEXT_TOKENS)
                lines[k] = b" ".join(toks)
        elif op == "token" and toks:
            del toks[rng.randrange(len(toks))]
            lines[k] = b" ".join(toks)
        elif op == "del_line":
            del lines[k]
        elif op == "dup_line":
            lines.insert(k, lines[k])
        elif op == "swap":
            j = rng.randrange(len(lines))
            lines[k], lines[j] = lines[j], lines[k]
    return b"\n".join(lines)


def _json_paths(node, path=()):
    yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _json_paths(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _json_paths(v, (*path, i))


def mutate_json(rng: random.Random, doc: dict) -> dict:
    """A glTF document with 1-3 structural edits: a value replaced (another type, an extreme number, an
    out-of-range index), a key deleted, a list item repeated."""
    doc = json.loads(json.dumps(doc))
    for _ in range(rng.randint(1, 3)):
        paths = [p for p in _json_paths(doc) if p]
        if not paths:
            break
        path = rng.choice(paths)
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        op = rng.choice(["replace", "replace", "replace", "delete", "repeat", "bump"])
        if op == "delete":
            del parent[key]
        elif op == "repeat" and isinstance(parent, list):
            parent.insert(key, json.loads(json.dumps(parent[key])))
        elif op == "bump" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] + rng.choice([-1, 1, 4, 1000, -1000])
        else:
            parent[key] = json.loads(json.dumps(rng.choice(JSON_VALUES)))
    return doc


def mutated_file(rng: random.Random, name: str, seed_bytes: dict[str, bytes]) -> bytes:
    """One mutated file of format ``name`` (a key of ``seeds()``)."""
    data = seed_bytes[name]
    how = rng.random()
    if name in (".gltf", ".glb") and how < 0.5:
        doc, blob = gltf_doc()
        doc = mutate_json(rng, doc)
        if rng.random() < 0.2:
            blob = truncate(rng, blob)
        if name == ".glb":
            return glb_bytes(doc, blob)
        buffers = doc.get("buffers")
        if isinstance(buffers, list) and buffers and isinstance(buffers[0], dict):
            return gltf_bytes(doc, blob)
        return json.dumps(doc).encode()
    if how < 0.2:
        return truncate(rng, data)
    if name in (".obj", ".ply", ".pbrt") and how < 0.6:
        return mutate_text(rng, data)
    return mutate_bytes(rng, data)


# -- running a case under limits -----------------------------------------------------------------------------
class _limits:
    """Wall-clock limit (SIGALRM -> CaseTimeout; main thread only) and tracemalloc peak for one case."""

    def __init__(self, seconds: float):
        self.seconds = seconds

    def __enter__(self):
        self._own_trace = not tracemalloc.is_tracing()
        if self._own_trace:
            tracemalloc.start()
        tracemalloc.reset_peak()
        self.t0 = time.perf_counter()
        self._old = None
        if self.seconds and hasattr(signal, "setitimer"):
            try:
                self._old = signal.signal(signal.SIGALRM, self._expired)
                signal.setitimer(signal.ITIMER_REAL, self.seconds)
            except ValueError:  # not the main thread: no time limit
                self._old = None
        return self

    def _expired(self, *_):
        raise CaseTimeout(f"over the {self.seconds:g} s time limit")

    def __exit__(self, *exc):
        if self._old is not None:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old)
        self.elapsed = time.perf_counter() - self.t0
        self.peak = tracemalloc.get_traced_memory()[1]
        if self._own_trace:
            tracemalloc.stop()
        return False


def _wrapped_internal_error(e: SceneError) -> BaseException | None:
    """The unexpected exception under a loader's safety-net SceneError, if clipgi's own code raised it (the
    innermost Python frame is in the package); a third-party parser's exception (trimesh's PLY reader) is the
    documented case of the safety net."""
    cause = e.__cause__
    if cause is None or isinstance(cause, (SceneError, *EXPECTED_CAUSES)):
        return None
    tb = cause.__traceback__
    last = None
    while tb is not None:
        last = tb.tb_frame.f_code.co_filename
        tb = tb.tb_next
    return cause if last is None or str(Path(last).resolve()).startswith(PACKAGE_DIR) else None


def run_case(fn, *, seconds: float = TIME_LIMIT_S, memory: int = MEMORY_LIMIT_BYTES) -> Outcome:
    """Run ``fn()`` under the limits and classify what happened (see the module docstring)."""
    detail, kind = "", "ok"
    lim = _limits(seconds)
    try:
        with lim, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            extra = fn() or {}
    except CaseTimeout as e:
        return Outcome("crash", f"hang: {e}", seconds)
    except SceneError as e:
        inner = _wrapped_internal_error(e)
        if inner is not None:
            kind, detail = "crash", f"SceneError wrapping {type(inner).__name__}: {e}"
        else:
            kind, detail = "rejected", str(e)
        extra = {}
    except np.linalg.LinAlgError as e:  # a ValueError, but NumPy's, from inside clipgi: a bug, not a rejection
        import traceback

        kind, detail, extra = "crash", f"LinAlgError: {e}\n{traceback.format_exc()}", {}
    except ValueError as e:
        kind, detail, extra = "rejected", f"{type(e).__name__}: {e}", {}
    except Exception as e:  # noqa: BLE001 - every other exception is what the fuzzer looks for
        import traceback

        kind, detail, extra = "crash", f"{type(e).__name__}: {e}\n{traceback.format_exc()}", {}
    out = Outcome(kind, detail, lim.elapsed, lim.peak, extra)
    if out.kind != "crash" and lim.peak > memory:
        out.kind, out.detail = "crash", f"memory: peak {lim.peak / 2**20:.0f} MiB > {memory / 2**20:.0f} MiB"
    return out


def load_bytes(name: str, data: bytes, extra_files: dict[str, bytes] | None = None, *, gi_frames: int = 0) -> dict:
    """Write ``data`` as fuzz<ext> (beside ``extra_files``) in a scratch folder and load it; the scene must have
    finite bounds and, when it loads, survive ``gi_frames`` frames of a tiny GI. Raises what the loader raises;
    AssertionError on a bad result."""
    ext = ".ply" if name == ".binply" else name
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for fname, content in (extra_files or {}).items():
            (d / fname).write_bytes(content)
        p = d / f"fuzz{ext}"
        p.write_bytes(data)
        try:
            s = clipgi.load(p)
        except SceneError as e:
            if str(p) not in str(e):
                raise AssertionError(f"the message does not name the file: {e}") from None
            raise
    assert isinstance(s, clipgi.Scene)
    lo, hi = s.bounds
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)), "non-finite scene bounds"
    if gi_frames:
        run_gi(s, random.Random(len(data)), gi_frames)
    return {"triangles": s.triangle_count}


# -- random valid scenes -------------------------------------------------------------------------------------
def _rotation(rng: random.Random) -> np.ndarray:
    q = np.array([rng.gauss(0, 1) for _ in range(4)])
    q /= max(np.linalg.norm(q), 1e-12)
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _transform(rng: random.Random, extent: float) -> np.ndarray:
    m = np.eye(4)
    scale = rng.choice([1.0, 1.0, rng.uniform(0.01, 3.0), 1e-6, 0.0])
    m[:3, :3] = _rotation(rng) * scale
    m[:3, 3] = [rng.uniform(-extent, extent) for _ in range(3)]
    return m


def random_scene(rng: random.Random) -> clipgi.Scene:
    """A random valid scene, 0-4 meshes (some degenerate), up to 3 instances, maybe a heightmap, lights, volumes,
    sun and sky -- everything through the public API."""
    s = clipgi.Scene("fuzz")
    extent = rng.choice([0.05, 1.0, 5.0, 30.0])
    for _ in range(rng.randint(0, 4)):
        n = rng.randint(3, 24)
        kind = rng.random()
        v = np.array([[rng.uniform(-extent, extent) for _ in range(3)] for _ in range(n)])
        if kind < 0.1:
            v[:] = v[0]  # every vertex the same point
        elif kind < 0.2:
            v = np.outer(np.linspace(0, 1, n), v[0])  # collinear
        faces = np.array([[rng.randrange(n) for _ in range(3)] for _ in range(rng.randint(0, 2 * n))], np.int64)
        kw = {}
        if rng.random() < 0.3:
            nrm = np.array([[rng.gauss(0, 1) for _ in range(3)] for _ in range(n)])
            kw["normals"] = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-9)
        if rng.random() < 0.3:
            kw["uvs"] = np.array([[rng.uniform(-2, 2), rng.uniform(-2, 2)] for _ in range(n)])
        if rng.random() < 0.2:
            kw["texture"] = clipgi.Texture(np.array([[[rng.random() for _ in range(3)]] * 2] * 2))
        emission = rng.choice([0.0, 0.0, 0.0, rng.uniform(0, 50), 1e4])
        mid = s.add_mesh(v, faces, albedo=[rng.random() for _ in range(3)], emission=emission,
                         transform=_transform(rng, extent) if rng.random() < 0.5 else None,
                         double_sided=rng.random() < 0.5, **kw)
        for _ in range(rng.choice([0, 0, 1, 3])):
            s.add_instance(mid, _transform(rng, extent))
    if rng.random() < 0.2:
        h, w = rng.randint(2, 9), rng.randint(2, 9)
        s.add_heightmap(np.array([[rng.uniform(-1, 1) * extent for _ in range(w)] for _ in range(h)]),
                        cell_size=rng.uniform(0.1, extent + 0.1), origin=(-extent, -extent))
    for _ in range(rng.choice([0, 0, 1, 2])):
        s.add_point_light([rng.uniform(-extent, extent) for _ in range(3)], rng.choice([0.0, 1.0, 1e6]) * rng.random(),
                          radius=rng.choice([0.0, 0.1]), range=rng.choice([None, 0.5, 100.0]))
    for _ in range(rng.choice([0, 0, 1])):
        outer = rng.uniform(0, 180)
        s.add_spot_light([rng.uniform(-extent, extent) for _ in range(3)],
                         [rng.gauss(0, 1), rng.gauss(0, 1) - 1.0, rng.gauss(0, 1)], rng.uniform(0, 100),
                         inner_angle_deg=rng.uniform(0, outer), outer_angle_deg=outer)
    for _ in range(rng.choice([0, 0, 1, 2])):
        lo = np.array([rng.uniform(-extent, extent) for _ in range(3)])
        hi = lo + np.array([rng.uniform(1e-3, extent) for _ in range(3)])
        (s.add_window_volume if rng.random() < 0.5 else s.add_indoor_volume)(lo, hi)
    if rng.random() < 0.8:
        s.sun = clipgi.Sun([rng.gauss(0, 1) for _ in range(3)], rng.choice([0.0, 3.0, 100.0, 1e6]))
    sky = rng.random()
    if sky < 0.5:
        s.sky = clipgi.UniformSky([rng.uniform(0, 10) for _ in range(3)])
    elif sky < 0.7:
        s.sky = clipgi.HosekWilkieSky([rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1)],
                                      turbidity=rng.uniform(1, 10), ground_albedo=rng.random())
    return s


def _world_triangles(scene) -> np.ndarray:
    tris = []
    for d in scene.draw_items():
        m = d.world_from_object
        p = d.mesh.vertices.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        tris.append(p[d.mesh.faces])
    return np.concatenate(tris) if tris else np.zeros((0, 3, 3))


def _sampled_gbuffer(rng: random.Random, scene, camera, size=(6, 4)) -> clipgi.GBuffer:
    """A small g-buffer: some pixels on random points of the scene's non-degenerate triangles, the rest background."""
    w, h = size
    tris = _world_triangles(scene)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]) if len(tris) else np.zeros((0, 3))
    ln = np.linalg.norm(n, axis=1) if len(n) else np.zeros(0)
    good = np.flatnonzero(ln > 1e-12)
    pos = np.zeros((h, w, 3))
    nrm = np.zeros((h, w, 3))
    nrm[..., 1] = 1.0
    alb = np.full((h, w, 3), 0.5)
    oid = np.full((h, w), -1)
    depth = np.full((h, w), np.inf)
    for y in range(h):
        for x in range(w):
            if not len(good) or rng.random() < 0.3:
                continue
            k = good[rng.randrange(len(good))]
            a, b = rng.random(), rng.random()
            if a + b > 1:
                a, b = 1 - a, 1 - b
            p = tris[k, 0] + a * (tris[k, 1] - tris[k, 0]) + b * (tris[k, 2] - tris[k, 0])
            pos[y, x], nrm[y, x], oid[y, x] = p, n[k] / ln[k], 0
            depth[y, x] = max(float(np.dot(p - camera.position, camera.forward)), camera.near)
    return clipgi.GBuffer(position=pos, normal=nrm, albedo=alb, object_id=oid, depth=depth, camera=camera)


def _finite_state(gi) -> None:
    from clipgi.packing import decode_rgb9e5_array

    for name, packed in (("voxel radiance", gi.voxels.radiance), ("probe irradiance", gi.probes.faces)):
        rgb = decode_rgb9e5_array(packed.reshape(-1))
        assert np.all(np.isfinite(rgb)), f"{name} holds NaN or Inf"


def run_gi(scene, rng: random.Random, frames: int = 2) -> dict:
    """``frames`` frames of a tiny GI around the scene (an edit and a sun change between them), then irradiance
    at random points; the state and the irradiance must be finite and >= 0."""
    lo, hi = scene.bounds
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
    with clipgi.GI(scene, "low", seed=rng.randrange(2**31), **GI_TINY) as gi:
        for f in range(frames):
            d = np.array([rng.gauss(0, 1) for _ in range(3)])
            d = d / max(np.linalg.norm(d), 1e-9)
            eye = centre + d * radius * rng.choice([0.0, 0.5, 2.0])
            target = eye + np.array([rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1) + 1e-3])
            up = (0.0, 1.0, 0.0) if abs(np.dot(target - eye, (0, 1, 0))) < 0.99 * np.linalg.norm(target - eye) \
                else (1.0, 0.0, 0.0)
            cam = clipgi.Camera(eye, target, up=up, width=6, height=4)
            gi.update(cam, _sampled_gbuffer(rng, scene, cam))
            if f == 0 and scene.meshes and rng.random() < 0.5:
                scene.remove(rng.choice(list(scene.meshes)))
            if f == 0 and rng.random() < 0.5:
                scene.sun = clipgi.Sun.from_angles(rng.uniform(-10, 90), rng.uniform(0, 360), rng.uniform(0, 100))
        _finite_state(gi)
        pts = np.array([[rng.uniform(lo[i] - 1, hi[i] + 1) for i in range(3)] for _ in range(8)])
        nrm = np.array([[rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1) + 1e-3] for _ in range(8)])
        e = gi.irradiance(pts, nrm)
        assert e.shape == (8, 3) and np.all(np.isfinite(e)), f"irradiance not finite: {e}"
        assert np.all(e >= -1e-4 * max(1.0, float(np.abs(e).max()))), f"negative irradiance: {e.min()}"
    return {"triangles": scene.triangle_count}


def scene_case(seed: int, frames: int = 2) -> dict:
    rng = random.Random(seed)
    return run_gi(random_scene(rng), rng, frames)


def warm_up() -> None:
    """Compile / load the GI's kernels once, outside any case's limits."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(3):
            try:
                scene_case(i, frames=1)
            except ValueError:
                pass


__all__ = ["MEMORY_LIMIT_BYTES", "TIME_LIMIT_S", "CaseTimeout", "Outcome", "load_bytes", "mutated_file",
           "random_scene", "run_case", "run_gi", "scene_case", "seeds", "side_files", "warm_up"]
