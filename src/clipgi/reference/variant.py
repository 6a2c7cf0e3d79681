"""Choosing and activating the Mitsuba 3 variant the reference bridge renders with.

``llvm_ad_rgb`` (vectorised, JIT-compiled on the CPU) is ~3x faster than ``scalar_rgb`` and lets the
irradiance estimator trace all rays of a batch in one wavefront call. But with an old system LLVM
(15) Dr.Jit's code generation aborts the *whole process* ("LLVM ERROR: Cannot select: fminimum"), which
no try/except can catch, so the LLVM variant is probed once in a subprocess and the answer is cached
for the life of this process. ``CLIPGI_MITSUBA_VARIANT`` overrides the choice (e.g. ``cuda_ad_rgb``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from functools import cache

PREFERRED_VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
VARIANT_ENV = "CLIPGI_MITSUBA_VARIANT"
PROBE_TIMEOUT_S = 120.0
INSTALL_HINT = 'the Mitsuba 3 reference renderer is not installed: pip install "clipgi[reference]"'

# Loads a scene and renders a few pixels, which forces Dr.Jit to JIT-compile (and so to hit the LLVM
# backend bug, if present) without touching the parent process.
_PROBE = """
import mitsuba as mi
mi.set_variant({variant!r})
scene = mi.load_dict({{"type": "scene", "integrator": {{"type": "path", "max_depth": 3}},
    "sky": {{"type": "constant"}}, "ball": {{"type": "sphere", "bsdf": {{"type": "diffuse"}}}},
    "cam": {{"type": "perspective", "to_world": mi.ScalarTransform4f().translate([0, 0, -4]),
             "film": {{"type": "hdrfilm", "width": 4, "height": 4}}}}}})
img = mi.render(scene, spp=2)
assert float(img.numpy().mean()) > 0
print("ok")
"""


def import_mitsuba():
    """The ``mitsuba`` module, or an ImportError that says how to install it."""
    try:
        import mitsuba
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(INSTALL_HINT) from e
    return mitsuba


@cache
def _variant_runs(variant: str) -> bool:
    """True when ``variant`` renders in a fresh interpreter (exit status 0 and 'ok' printed)."""
    try:
        r = subprocess.run([sys.executable, "-c", _PROBE.format(variant=variant)], capture_output=True, check=False,
                           text=True, timeout=PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0 and r.stdout.strip().endswith("ok")


def select_variant() -> str:
    """The Mitsuba variant to use: $CLIPGI_MITSUBA_VARIANT if set, else ``llvm_ad_rgb`` when it runs
    here (probed once per process, in a subprocess), else ``scalar_rgb``."""
    mi = import_mitsuba()
    forced = os.environ.get(VARIANT_ENV, "").strip()
    if forced:
        if forced not in mi.variants():
            raise ValueError(f"{VARIANT_ENV}={forced!r} is not a Mitsuba variant of this build; "
                             f"available: {', '.join(mi.variants())}")
        if not forced.endswith("_rgb"):
            raise ValueError(f"{VARIANT_ENV}={forced!r}: clipgi compares linear RGB, use an *_rgb variant")
        return forced
    if PREFERRED_VARIANT in mi.variants() and _variant_runs(PREFERRED_VARIANT):
        return PREFERRED_VARIANT
    return FALLBACK_VARIANT


def activate(variant: str | None = None):
    """Set the Mitsuba variant (``select_variant()`` when None) and return the ``mitsuba`` module."""
    mi = import_mitsuba()
    variant = variant or select_variant()
    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi


def is_vectorized(variant: str) -> bool:
    """Whether a variant traces whole wavefronts per call (llvm_*/cuda_*) or one ray (scalar_*)."""
    return not variant.startswith("scalar")
