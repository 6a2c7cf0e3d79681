"""The OpenGL context the renderer draws with (moderngl, GL 3.3 core or newer), and the decision to do without.

Where no context can be made (no GPU driver, no Mesa EGL) -- or ``CLIPGI_NO_GL=1`` says not to try -- the
renderer falls back to the CPU (clipgi.render.embree_renderer: the g-buffer ray-cast with Embree). That is said
once per process, as a warning on the ``clipgi`` logger (stderr unless logging is configured), with the
packages that would give OpenGL back. :func:`gl_context_or_none` makes the decision; a failure is remembered,
so later renderers do not try again.
"""

from __future__ import annotations

import functools
import logging
import os
import weakref

import moderngl

from ..config import RENDER_BACKENDS  # noqa: F401 -- Renderer(backend=...), GIConfig.render_backend

MIN_GL_VERSION = 330  # GLSL 330: MRT with explicit locations, integer targets, instancing
NO_GL_ENV = "CLIPGI_NO_GL"  # "1" (any value but "" / "0"): never try OpenGL, render on the CPU with Embree
GL_FIX = ("install Mesa's EGL and drivers (Debian / Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri; "
          "Fedora: dnf install mesa-libEGL mesa-dri-drivers) or your GPU's driver")

log = logging.getLogger("clipgi")
_gl_failure: str | None = None  # why the last context creation failed (then not tried again)
_said: set = set()  # the one-time messages already given
# The standalone contexts made here. Each is current only while clipgi draws with it (made_current): moderngl
# issues GL calls to whichever context is current on the thread, so with two renderers alive (two GIs, or a GI
# and your own Renderer) the one made last was current for both, and the first drew with the second's object
# names -- after a scene.remove the floor of a room came out as the ground under it, the object ids shifted.
_standalone: weakref.WeakSet = weakref.WeakSet()


def gl_disabled() -> bool:
    """True when the environment says not to use OpenGL (``CLIPGI_NO_GL`` set to anything but "" or "0")."""
    return os.environ.get(NO_GL_ENV, "").strip() not in ("", "0")


def _say_once(key: str, message: str) -> None:
    if key not in _said:
        _said.add(key)
        log.warning(message)


def gl_context_or_none() -> moderngl.Context | None:
    """A context as :func:`create_context` makes it, or None -- said once per process -- when ``CLIPGI_NO_GL`` is set
    or no context can be created (the failure is remembered: later calls return None at once)."""
    global _gl_failure
    if gl_disabled():
        _say_once("disabled", f"clipgi: OpenGL off ({NO_GL_ENV}={os.environ.get(NO_GL_ENV)}): g-buffers are "
                              "ray-cast on the CPU with Embree (sun shadows by shadow rays)")
        return None
    if _gl_failure is None:
        ctx, errors = _try_contexts()
        if ctx is not None:
            return ctx
        _gl_failure = "; ".join(errors)
    _say_once("failed", f"clipgi: no OpenGL 3.3 context ({_gl_failure}) -- rendering on the CPU instead: g-buffers "
                        "ray-cast with Embree, sun shadows by shadow rays (slower). For the GPU rasterizer "
                        f"{GL_FIX}; {NO_GL_ENV}=1 chooses the CPU without trying OpenGL.")
    return None


def _headless() -> bool:
    return os.environ.get("CLIPGI_HEADLESS", "") == "1" or not os.environ.get("DISPLAY")


def _try_contexts() -> tuple[moderngl.Context | None, list[str]]:
    """(a context, []) or (None, why each attempt failed)."""
    os.environ.setdefault("MESA_SHADER_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "clipgi-mesa"))
    attempts = [{"backend": "egl"}] if _headless() else [{}, {"backend": "egl"}]
    errors = []
    for kwargs in attempts:
        try:
            ctx = moderngl.create_standalone_context(require=MIN_GL_VERSION, **kwargs)
        except Exception as e:  # noqa: BLE001 -- moderngl raises plain Exception per backend
            errors.append(f"{kwargs.get('backend', 'default')}: {e}")
            continue
        _standalone.add(ctx)
        return ctx, []
    return None, errors


def create_context() -> moderngl.Context:
    """A standalone moderngl context.

    Headless (no ``DISPLAY`` or ``CLIPGI_HEADLESS=1``): EGL. Otherwise the platform's ordinary standalone
    context, falling back to EGL. Raises RuntimeError naming both failures, and the fix, when neither works.
    """
    ctx, errors = _try_contexts()
    if ctx is None:
        raise RuntimeError("clipgi could not create an OpenGL >= 3.3 context (" + "; ".join(errors) + "): "
                           + GL_FIX + f"; or use the CPU renderer (Renderer(backend='embree') or {NO_GL_ENV}=1)")
    return ctx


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


# Pixel masks for the full-screen passes. llvmpipe (the CPU runs the shaders) executes both sides of every
# branch with the lanes masked, and an early `return` or `discard` skips nothing: a sky pixel in a SIMD group of
# surface pixels, or one in a group of sky pixels, pays for the whole shader. What does skip a block of pixels
# is the early depth test (a shader that writes no depth and never discards): so a pass that should shade only
# some pixels draws its full-screen triangle (at window depth 1.0, FULLSCREEN_VERTEX_SHADER) into a framebuffer
# whose depth attachment says which -- the g-buffer's own depth (1.0 on the sky, cleared; < 1 on surfaces) or a
# mask pass's gl_FragDepth (0 = shade, 1 = skip) -- with depth writes off.
MASK_SHADE = ">"      # 1.0 > stored: the surfaces of the g-buffer depth, the 0s of a mask
MASK_BACKGROUND = "<="  # 1.0 <= stored: the g-buffer depth's sky


def masked_framebuffer(ctx, cache: dict, name: str, colors, depth) -> moderngl.Framebuffer:
    """A framebuffer of ``colors`` with ``depth`` (a depth texture) attached, kept in ``cache`` under ``name``
    while the attachments are the same objects (remade when a target is resized); depth writes off."""
    key = tuple(id(t) for t in colors) + (id(depth),)
    got = cache.get(name)
    if got is not None and got[0] == key:
        return got[1]
    if got is not None:
        got[1].release()
    fbo = ctx.framebuffer(list(colors), depth) if colors else ctx.framebuffer(depth_attachment=depth)
    fbo.depth_mask = False
    cache[name] = (key, fbo, tuple(colors) + (depth,))  # the objects kept alive, so their ids stay theirs
    return fbo


def release_framebuffers(cache: dict) -> None:
    for got in cache.values():
        got[1].release()
    cache.clear()


def draw_masked(ctx, fbo, vao, func: str = MASK_SHADE) -> None:
    """The full-screen triangle of ``vao`` into ``fbo`` (a masked_framebuffer), only where the depth test
    ``func`` (MASK_SHADE / MASK_BACKGROUND) passes against its depth attachment; the depth test is off after."""
    fbo.use()
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.depth_func = func
    vao.render(moderngl.TRIANGLES, vertices=3)
    ctx.disable(moderngl.DEPTH_TEST)


def make_current(ctx) -> None:
    """Make ``ctx`` the thread's current context if clipgi made it (a standalone context); it stays current
    after, as the last one made did before (code that draws between clipgi's calls keeps working). Contexts
    clipgi did not make (the viewer's window) are left as they are."""
    if ctx is not None and ctx in _standalone:
        ctx.mglo.__enter__()  # glcontext: eglMakeCurrent (the previous context is only remembered, not restored)


def made_current(method):
    """Decorator for methods of objects holding ``self.ctx``: make_current(self.ctx) before the method runs."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        make_current(getattr(self, "ctx", None))
        return method(self, *args, **kwargs)

    return wrapper
