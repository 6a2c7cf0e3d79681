"""Scene loaders: ``load(path, **options) -> Scene`` for glTF 2.0 (.gltf/.glb), OBJ+MTL, PLY and a
pbrt-v4 subset. Every failure is a :class:`clipgi.SceneError` whose message names the file; things that
are skipped or approximated produce a :class:`LoaderWarning` naming the file.

Options (all formats): ``name`` overrides ``scene.name`` (default: the file stem).
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path

from ...errors import InputTypeError, SceneError
from ..scene import Scene
from .common import LoaderWarning, fail

SUPPORTED_EXTENSIONS = (".gltf", ".glb", ".obj", ".ply", ".pbrt")


def _loader_for(ext: str):
    if ext in (".gltf", ".glb"):
        from .gltf import load_gltf

        return load_gltf
    if ext == ".obj":
        from .obj import load_obj

        return load_obj
    if ext == ".ply":
        from .ply import load_ply

        return load_ply
    if ext == ".pbrt":
        from .pbrt import load_pbrt

        return load_pbrt
    return None


def load(path, **options) -> Scene:
    """Load a scene file into a new :class:`Scene` (``scene.source`` = the path, ``scene.name`` = the
    stem unless ``name=`` is given). Raises SceneError on a missing file, an unsupported extension or
    bad content; third-party parser errors are wrapped into SceneError too."""
    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"path must be a file name (str or os.PathLike), got {type(path).__name__}")
    if not str(path).strip():
        raise SceneError("path is empty: give a scene file (.gltf .glb .obj .ply .pbrt)")
    p = Path(path)
    if not p.exists():
        raise fail(p, "file does not exist")
    if not p.is_file():
        raise fail(p, "is not a file")
    ext = p.suffix.lower()
    loader = _loader_for(ext)
    if loader is None:
        raise fail(
            p, f"unsupported extension {ext or '(none)'!r}; supported: {', '.join(SUPPORTED_EXTENSIONS)}"
        )
    name = options.pop("name", None)
    sig = inspect.signature(loader)
    try:  # an option this format does not take: InputTypeError (a TypeError, as Python's own, and a ValueError)
        sig.bind(p, **options)
    except TypeError:
        takes = [n for n in list(sig.parameters)[1:]] + ["name"]
        raise InputTypeError(f"{p}: unknown option(s) {sorted(options)} for {ext} files; it takes: "
                             f"{', '.join(takes)}") from None
    try:
        scene = loader(p, **options)
    except SceneError as e:
        if e.path is None:  # raised by the scene model (Mesh validation, ...): add the file name
            raise SceneError(str(e), str(p)) from None
        raise
    except (RecursionError, MemoryError) as e:
        raise fail(
            p, f"cannot read {ext[1:]} file: {type(e).__name__} (file too deeply nested or too large)"
        ) from None
    except Exception as e:
        raise fail(p, f"cannot read {ext[1:]} file: {type(e).__name__}: {e}") from e
    scene.source = str(p)
    scene.name = name if name is not None else p.stem
    return scene


__all__ = ["SUPPORTED_EXTENSIONS", "LoaderWarning", "load"]
