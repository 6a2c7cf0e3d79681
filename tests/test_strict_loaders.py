"""Strict loaders (issue 17): a glTF without its required ``asset`` (the file ``{}``) and a glTF / GLB whose
buffers are missing or short -- byteLength beyond the data, a view or accessor outside its buffer, a missing
external .bin -- raise SceneError naming the file and what is wrong, instead of loading as an empty or partial
scene. The valid file each case starts from loads (test_loaders.py's round trip)."""

from __future__ import annotations

import base64
import json

import pytest
from test_loaders import _gltf_doc, _write_glb, _write_gltf

import clipgi
from clipgi import SceneError
from clipgi.errors import InputTypeError


def _doc():
    doc, blob = _gltf_doc()
    return json.loads(json.dumps(doc)), blob


def _gltf_with_uri(tmp_path, doc, blob, name="s.gltf"):
    """A .gltf whose buffer 0 is an external s.bin holding ``blob``."""
    doc["buffers"][0]["uri"] = "s.bin"
    (tmp_path / "s.bin").write_bytes(blob)
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize("text,word", [
    ("{}", "asset"),
    ('{"scenes": [], "nodes": []}', "asset"),
    ('{"asset": "2.0"}', "asset"),
    ('{"asset": {}}', "version"),
    ('{"asset": {"version": 2}}', "version"),
    ('{"asset": {"version": "1.0"}}', "not supported"),
])
def test_gltf_without_a_valid_asset_is_an_error(tmp_path, text, word):
    p = tmp_path / "a.gltf"
    p.write_text(text)
    with pytest.raises(SceneError, match=word) as e:
        clipgi.load(p)
    assert str(p) in str(e.value)


def test_glb_without_asset_is_an_error(tmp_path):
    p = tmp_path / "a.glb"
    _write_glb(p, {}, b"")
    with pytest.raises(SceneError, match="asset"):
        clipgi.load(p)


def test_minimal_valid_gltf_loads_empty(tmp_path):
    p = tmp_path / "a.gltf"
    p.write_text('{"asset": {"version": "2.0"}}')
    s = clipgi.load(p)
    assert s.triangle_count == 0 and not s.meshes


def _edit(doc, blob, how):
    how(doc)
    return doc, blob


BUFFER_CASES = {
    # name: (edit of the document, word the message must hold)
    "byteLength beyond the data": (lambda d: d["buffers"][0].update(byteLength=d["buffers"][0]["byteLength"] + 4),
                                   "truncated"),
    "byteLength missing": (lambda d: d["buffers"][0].pop("byteLength"), "byteLength"),
    "byteLength negative": (lambda d: d["buffers"][0].update(byteLength=-1), "byteLength"),
    "byteLength a string": (lambda d: d["buffers"][0].update(byteLength="92"), "byteLength"),
    "no buffers at all": (lambda d: d.pop("buffers"), "buffers"),
    "bufferView of a missing buffer": (lambda d: d["bufferViews"][0].update(buffer=3), "buffers index 3"),
    "bufferView without buffer": (lambda d: d["bufferViews"][0].pop("buffer"), "buffers index None"),
    "bufferView beyond its buffer": (lambda d: d["bufferViews"][2].update(byteOffset=90), "bufferView 2"),
    "bufferView byteLength missing": (lambda d: d["bufferViews"][0].pop("byteLength"), "byteLength"),
    "bufferView byteOffset fractional": (lambda d: d["bufferViews"][0].update(byteOffset=0.5), "byteOffset"),
    "bufferView byteStride negative": (lambda d: d["bufferViews"][0].update(byteStride=-12), "byteStride"),
    "accessor beyond its bufferView": (lambda d: d["accessors"][0].update(count=5), "accessor 0"),
    "accessor offset beyond its bufferView": (lambda d: d["accessors"][2].update(byteOffset=4), "accessor 2"),
    "accessor count missing": (lambda d: d["accessors"][0].pop("count"), "count"),
    "accessor count negative": (lambda d: d["accessors"][1].update(count=-4), "count"),
    "accessor of a missing bufferView": (lambda d: d["accessors"][0].update(bufferView=9), "bufferViews index 9"),
    "accessor type unknown": (lambda d: d["accessors"][0].update(type="VEC5"), "accessor 0"),
    "sparse count beyond count": (lambda d: d["accessors"][1].update(
        sparse={"count": 9, "indices": {"bufferView": 2, "componentType": 5123}, "values": {"bufferView": 1}}),
        "sparse count"),
}


@pytest.mark.parametrize("kind", ["gltf", "glb"])
@pytest.mark.parametrize("case", sorted(BUFFER_CASES))
def test_missing_or_short_buffers_are_errors(tmp_path, kind, case):
    edit, word = BUFFER_CASES[case]
    doc, blob = _edit(*_doc(), edit)
    p = tmp_path / f"s.{kind}"
    if kind == "glb":
        _write_glb(p, doc, blob)
    elif "buffers" in doc:
        _write_gltf(p, doc, blob)
    else:
        p.write_text(json.dumps(doc))
    with pytest.raises(SceneError, match=word) as e:
        clipgi.load(p)
    assert str(p) in str(e.value)


def test_external_bin_missing_or_short(tmp_path):
    doc, blob = _doc()
    p = _gltf_with_uri(tmp_path, doc, blob)
    assert clipgi.load(p).triangle_count == 6  # the valid file
    (tmp_path / "s.bin").write_bytes(blob[:-8])
    with pytest.raises(SceneError, match="buffer 0 is truncated"):
        clipgi.load(p)
    (tmp_path / "s.bin").unlink()
    with pytest.raises(SceneError, match="s.bin.*not found"):
        clipgi.load(p)


def test_data_uri_short(tmp_path):
    doc, blob = _doc()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob[:40]).decode()
    p = tmp_path / "s.gltf"
    p.write_text(json.dumps(doc))
    with pytest.raises(SceneError, match=f"truncated: byteLength {len(blob)}, 40 bytes present"):
        clipgi.load(p)


def test_glb_without_its_bin_chunk_or_with_a_short_one(tmp_path):
    doc, _ = _doc()
    p = tmp_path / "s.glb"
    _write_glb(p, doc, b"")  # the document still says the blob's byteLength
    with pytest.raises(SceneError, match="truncated"):
        clipgi.load(p)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    import struct

    p.write_bytes(struct.pack("<III", 0x46546C67, 2, 20 + len(js)) + struct.pack("<II", len(js), 0x4E4F534A) + js)
    with pytest.raises(SceneError, match="no uri and there is no GLB binary chunk"):
        clipgi.load(p)


def test_view_inside_the_padding_but_past_byte_length(tmp_path):
    """A GLB's BIN chunk is padded to 4 bytes; a view into the padding is past the buffer's byteLength."""
    doc, blob = _doc()
    blob = blob + b"\0" * (2 + (-len(blob) % 4))  # 2 bytes short of a multiple of 4: the chunk pads them
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["bufferViews"][2]["byteLength"] = len(blob) + 2 - 80  # into the padding
    p = tmp_path / "s.glb"
    _write_glb(p, doc, blob)
    with pytest.raises(SceneError, match="bufferView 2"):
        clipgi.load(p)


def test_unknown_load_option_names_it(tmp_path):
    p = tmp_path / "a.gltf"
    p.write_text('{"asset": {"version": "2.0"}}')
    with pytest.raises(InputTypeError, match="colour"):
        clipgi.load(p, colour="red")
