"""The OpenGL context the renderer draws with (moderngl, GL 3.3 core or newer)."""

from __future__ import annotations

import os

import moderngl

MIN_GL_VERSION = 330  # GLSL 330: MRT with explicit locations, integer targets, instancing


def _headless() -> bool:
    return os.environ.get("CLIPGI_HEADLESS", "") == "1" or not os.environ.get("DISPLAY")


def create_context() -> moderngl.Context:
    """A standalone moderngl context.

    Headless (no ``DISPLAY`` or ``CLIPGI_HEADLESS=1``): EGL. Otherwise the platform's ordinary standalone
    context, falling back to EGL. Raises RuntimeError naming both failures when neither works.
    """
    os.environ.setdefault("MESA_SHADER_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "clipgi-mesa"))
    attempts = [{"backend": "egl"}] if _headless() else [{}, {"backend": "egl"}]
    errors = []
    for kwargs in attempts:
        try:
            ctx = moderngl.create_standalone_context(require=MIN_GL_VERSION, **kwargs)
        except Exception as e:  # noqa: BLE001 -- moderngl raises plain Exception per backend
            errors.append(f"{kwargs.get('backend', 'default')}: {e}")
            continue
        return ctx
    raise RuntimeError("clipgi could not create an OpenGL >= 3.3 context (" + "; ".join(errors) + "). "
                       "Headless machines need EGL (Mesa's libEGL, e.g. apt-get install libegl1 libgl1-mesa-dri).")


def ensure_color_target(owner, size, dtype: str) -> None:
    """(Re)make ``owner.target`` (an RGBA texture of ``dtype``) and ``owner.fbo`` when ``owner.size`` differs from
    ``size``: the full-screen passes' one colour target, kept between frames of the same size."""
    if owner.size == size:
        return
    if owner.fbo is not None:
        owner.fbo.release()
        owner.target.release()
    owner.target = owner.ctx.texture(size, 4, dtype=dtype)
    owner.fbo = owner.ctx.framebuffer([owner.target])
    owner.size = size
