"""Shared test fixtures: where the third-party scenes live, and GL / Mitsuba availability."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("MESA_SHADER_CACHE_DIR", os.path.join(tempfile.gettempdir(), "clipgi-mesa-cache"))

REPO = Path(__file__).resolve().parent.parent
# ../shared beside the repository (the CI clone has a copy there too); CLIPGI_SHARED overrides.
SHARED = Path(os.environ.get("CLIPGI_SHARED", REPO.parent / "shared"))
SCENES = SHARED / "scenes"


def shared_scene(relative: str) -> Path:
    """Path of a file under ../shared/scenes, or skip the test saying what is missing."""
    p = SCENES / relative
    if not p.exists():
        pytest.skip(f"third-party scene {relative} not found under {SCENES} (set CLIPGI_SHARED)")
    return p


@pytest.fixture(scope="session")
def gl_context():
    """One headless moderngl context for the whole session, or skip with the reason."""
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as e:  # no EGL / no Mesa on this machine
        pytest.skip(f"no headless OpenGL context (EGL): {e}")
    yield ctx
    ctx.release()
