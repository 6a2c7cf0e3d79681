"""Fidelity harness: clipgi against Mitsuba 3 path tracing (and the Tungsten renders shipped with two scenes).

    from clipgi.fidelity import compare_scene, get_scene
    result = compare_scene(get_scene("cornell_box"), frames=20)
    print(format_table([result]))

``clipgi compare`` is the command line; ``clipgi compare --all --readme README.md`` regenerates the README's
Fidelity section. Needs the ``reference`` extra (Mitsuba 3, scikit-image, matplotlib).
"""

from .compare import (
    LABELS,
    METHODS,
    LeakResult,
    MethodResult,
    ReferenceResult,
    SceneResult,
    compare_scene,
    leak_test,
    pick_points,
)
from .scenes import SCENES, FidelityScene, for_builtin, for_file
from .scenes import get as get_scene

__all__ = [
    "LABELS",
    "METHODS",
    "SCENES",
    "FidelityScene",
    "LeakResult",
    "MethodResult",
    "ReferenceResult",
    "SceneResult",
    "compare_scene",
    "for_builtin",
    "for_file",
    "get_scene",
    "leak_test",
    "pick_points",
]
