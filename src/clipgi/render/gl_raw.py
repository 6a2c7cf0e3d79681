"""The few raw OpenGL calls moderngl does not offer, through ctypes and the EGL / GLX proc address.

moderngl 5.13 creates 3-D textures only with the internal formats its (components, dtype) pairs name, and
GL_RGB9_E5 is not one of them (``Context.texture`` takes ``internal_format``, ``texture3d`` does not). So the
irradiance faces' texture is made here: immutable storage (glTexStorage3D) in GL_RGB9_E5, plus a texture view
of the same storage as GL_R32UI (both are in GL's 32-bit view class), through which a compute shader writes the
packed words with imageStore (image units have no RGB9_E5 format). Bound by name on a texture unit, it is
sampled by moderngl programs like any other texture.
"""

from __future__ import annotations

import ctypes
import ctypes.util

TEXTURE_3D = 0x806F
RGB9_E5 = 0x8C3D
R32UI = 0x8236
RGB = 0x1907
UNSIGNED_INT_5_9_9_9_REV = 0x8C3E
TEXTURE0 = 0x84C0
TEXTURE_MIN_FILTER, TEXTURE_MAG_FILTER, NEAREST = 0x2801, 0x2800, 0x2600
WRITE_ONLY = 0x88B9
UNPACK_ALIGNMENT = 0x0CF5

_U, _I, _P = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p
_SIGNATURES = {
    "glGenTextures": (_I, ctypes.POINTER(_U)),
    "glDeleteTextures": (_I, ctypes.POINTER(_U)),
    "glBindTexture": (_U, _U),
    "glActiveTexture": (_U,),
    "glTexStorage3D": (_U, _I, _U, _I, _I, _I),
    "glTexSubImage3D": (_U, _I, _I, _I, _I, _I, _I, _I, _U, _U, _P),
    "glTextureView": (_U, _U, _U, _U, _U, _U, _U, _U),
    "glTexParameteri": (_U, _U, _I),
    "glBindImageTexture": (_U, _U, _I, ctypes.c_ubyte, _I, _U, _U),
    "glPixelStorei": (_U, _I),
}


class RawGL:
    """RawGL(): the functions of _SIGNATURES for the current context (EGL's loader, else GLX's)."""

    def __init__(self):
        loader = None
        for lib, name in (("EGL", "eglGetProcAddress"), ("GL", "glXGetProcAddressARB")):
            path = ctypes.util.find_library(lib) or f"lib{lib}.so.1"
            try:
                f = getattr(ctypes.CDLL(path), name)
            except (OSError, AttributeError):
                continue
            f.restype, f.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
            loader = f
            break
        if loader is None:
            raise RuntimeError("no EGL or GLX proc-address loader: cannot create GL_RGB9_E5 textures")
        for name, args in _SIGNATURES.items():
            p = loader(name.encode())
            if not p:
                raise RuntimeError(f"OpenGL function {name} is not available (GL 4.3+ is needed)")
            setattr(self, name[2:], ctypes.CFUNCTYPE(None, *args)(p))
        p = loader(b"glGetError")
        self.GetError = ctypes.CFUNCTYPE(_U)(p)

    def gen_texture(self) -> int:
        ids = (_U * 1)()
        self.GenTextures(1, ids)
        return int(ids[0])

    def delete_texture(self, name: int) -> None:
        ids = (_U * 1)(name)
        self.DeleteTextures(1, ids)

    def clear_errors(self) -> int:
        """Drain GL's error flags (set by earlier calls of anyone); returns the first one (0: none)."""
        first = 0
        for _ in range(16):
            e = self.GetError()
            if not e:
                break
            first = first or e
        return first

    def check(self, what: str) -> None:
        e = self.GetError()
        if e:
            raise RuntimeError(f"OpenGL error 0x{e:x} in {what}")
