"""The irradiance volume and everything that computes it: storage (volume), the one sampler (sampling),
probe naming (addressing), scene intersection (intersect), nudging out of walls (nudge), tracing and
blending (update), new probes after a scroll (init), the per-frame choice (selection) and the per-frame step
(frame.update_probes).

The tracing modules need clipgi.trace.voxel_march; they are imported lazily so that the storage and the
sampler stay importable on their own.
"""

from .volume import (
    WEIGHT_BURIED,
    WEIGHT_CONVERGED,
    WEIGHT_COPIED,
    WEIGHT_EMPTY,
    WEIGHT_FIRST_RAYCAST,
    WEIGHT_SKY_CHANGED,
    WEIGHT_VALID,
    IrradianceVolume,
)

_LAZY = {
    "trace_probes": "update", "blend_weight_value": "update",
    "init_new_probes": "init", "copy_probes_from_coarser": "init", "reset_after_sky_change": "init",
    "select_probes": "selection", "candidate_map": "selection", "SelectionState": "selection",
    "ProbeSelection": "selection",
    "probes_intersect": "intersect",
    "probe_ids_in_box": "addressing", "voxel_kernel_args": "addressing",
    "update_probes": "frame",
}

__all__ = [
    "WEIGHT_BURIED",
    "WEIGHT_CONVERGED",
    "WEIGHT_COPIED",
    "WEIGHT_EMPTY",
    "WEIGHT_FIRST_RAYCAST",
    "WEIGHT_SKY_CHANGED",
    "WEIGHT_VALID",
    "IrradianceVolume",
]
__all__ += list(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
