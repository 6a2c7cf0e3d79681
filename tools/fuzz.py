"""The long fuzz run (issue 17): mutated / truncated scene files and random valid scenes, many thousand cases.

    python tools/fuzz.py --cases 5000 --seed 1            # the run the README reports
    python tools/fuzz.py --cases 200 --scene-fraction 1   # random scenes through the GI only
    python tools/fuzz.py --replay fuzz-crashes/0042.glb   # one saved input again, with its traceback
    python tools/fuzz.py --engine atheris --cases 20000   # coverage-guided file fuzzing (pip install atheris)

The cases are those of tests/fuzz_cases.py (its docstring says what is allowed and what is a crash); the short
version of the same run is tests/test_loaders_fuzz.py. Each case i is seeded from (--seed, i), so a run repeats
exactly. A case is a file case (a seed file of one of the formats, mutated at the byte, token or glTF-JSON level,
or truncated, then loaded; a loaded scene goes through two frames of a tiny GI with probability --gi-fraction)
or, with probability --scene-fraction, a random valid scene built through the API and run through the GI. Every
case has a wall-clock limit and a memory bound (tracemalloc's peak). Crashing inputs are saved under --out
(the file, and a .txt with the error; a scene case as a .txt naming its seed); the run prints the case count
and the crash count at the end, and exits 1 when there was a crash.
"""

from __future__ import annotations

import argparse
import collections
import json
import random
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO / "src"), str(REPO / "tests")]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", type=int, default=2000, help="number of cases (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="run seed: case i is seeded from (seed, i)")
    p.add_argument("--scene-fraction", type=float, default=0.05,
                   help="share of cases that are random valid scenes through the GI (default 0.05)")
    p.add_argument("--gi-fraction", type=float, default=0.1,
                   help="share of successfully loaded files that also run two GI frames (default 0.1)")
    p.add_argument("--time-limit", type=float, default=None, help="seconds per case (default fuzz_cases.TIME_LIMIT_S)")
    p.add_argument("--memory-limit-mb", type=float, default=None,
                   help="tracemalloc peak per case, MiB (default fuzz_cases.MEMORY_LIMIT_BYTES)")
    p.add_argument("--out", default="fuzz-crashes", help="folder for crashing inputs and summary.json")
    p.add_argument("--engine", choices=("random", "atheris"), default="random",
                   help="random: the seeded mutators (default); atheris: libFuzzer's coverage-guided mutations of "
                        "the seed files (file cases only)")
    p.add_argument("--replay", metavar="FILE", help="load one saved input and show what happens")
    p.add_argument("--replay-scene", type=int, metavar="SEED", help="run one random scene case again")
    return p


def _check(args) -> None:
    if args.cases < 1:
        raise SystemExit("fuzz.py: error: --cases must be >= 1")
    for name in ("scene_fraction", "gi_fraction"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise SystemExit(f"fuzz.py: error: --{name.replace('_', '-')} must be in [0, 1]")


def _save(out: Path, i: int, name: str | None, data: bytes | None, detail: str, seed_text: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"{i:06d}"
    if data is not None:
        ext = ".ply" if name == ".binply" else name
        stem.with_suffix(ext).write_bytes(data)
    stem.with_suffix(".txt").write_text(f"{seed_text}\n{detail}\n")
    return stem


def run_random(args) -> int:
    import fuzz_cases as fc
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    limits = {"seconds": args.time_limit or fc.TIME_LIMIT_S,
              "memory": int(args.memory_limit_mb * 2**20) if args.memory_limit_mb else fc.MEMORY_LIMIT_BYTES}
    out = Path(args.out)
    console.print(f"fuzz: warming up (kernels), seed {args.seed}, {args.cases} cases, limits {limits['seconds']:g} s "
                  f"and {limits['memory'] / 2**20:.0f} MiB a case")
    fc.warm_up()
    seeds, side = fc.seeds(), fc.side_files()
    names = sorted(seeds)
    counts = collections.Counter()
    crashes: list[dict] = []
    scene_rejections: list[str] = []  # a valid scene the GI refused (allowed, but worth a look)
    slowest = (0.0, "")
    peak = (0, "")
    t0 = time.perf_counter()
    columns = (TextColumn("[bold]fuzz"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[status]}"),
               TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=console) as progress:
        task = progress.add_task("fuzz", total=args.cases, status="")
        for i in range(args.cases):
            rng = random.Random(f"{args.seed}:{i}")
            if rng.random() < args.scene_fraction:
                kind, name, data = "scene", None, None
                scene_seed = rng.randrange(2**32)
                outcome = fc.run_case(lambda s=scene_seed: fc.scene_case(s), **limits)
                what = f"scene case, --replay-scene {scene_seed}"
            else:
                kind = "file"
                name = rng.choice(names)
                data = fc.mutated_file(rng, name, seeds)
                frames = 2 if rng.random() < args.gi_fraction else 0
                outcome = fc.run_case(lambda n=name, d=data, f=frames: fc.load_bytes(n, d, side, gi_frames=f),
                                      **limits)
                what = f"file case {name}, {len(data)} bytes, gi_frames {frames}"
            counts[f"{kind} {outcome.kind}"] += 1
            if kind == "scene" and outcome.kind == "rejected" and len(scene_rejections) < 20:
                scene_rejections.append(f"{what}: {outcome.detail.splitlines()[0][:200]}")
            if outcome.seconds > slowest[0]:
                slowest = (outcome.seconds, what)
            if outcome.peak_bytes > peak[0]:
                peak = (outcome.peak_bytes, what)
            if outcome.crashed:
                path = _save(out, i, name, data, outcome.detail, f"case {i} of seed {args.seed}: {what}")
                crashes.append({"case": i, "what": what, "detail": outcome.detail.splitlines()[0], "saved": str(path)})
                progress.console.print(f"[red]crash[/red] case {i} ({what}): {outcome.detail.splitlines()[0][:160]}")
            progress.update(task, advance=1, status=f"crashes {len(crashes)}")
    wall = time.perf_counter() - t0
    summary = {"cases": args.cases, "crashes": len(crashes), "seed": args.seed, "wall_s": round(wall, 1),
               "outcomes": dict(sorted(counts.items())), "slowest_case_s": round(slowest[0], 3),
               "slowest_case": slowest[1], "peak_case_mib": round(peak[0] / 2**20, 1), "peak_case": peak[1],
               "time_limit_s": limits["seconds"], "memory_limit_mib": limits["memory"] / 2**20,
               "crash_list": crashes, "scene_rejections": scene_rejections}
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"fuzz: {args.cases} cases, {len(crashes)} crashes in {wall:.0f} s (seed {args.seed})")
    for k, v in sorted(counts.items()):
        print(f"  {k:16s} {v}")
    print(f"  slowest case {slowest[0]:.2f} s ({slowest[1]}); largest peak {peak[0] / 2**20:.1f} MiB ({peak[1]})")
    for r in scene_rejections[:5]:
        print(f"  a random scene rejected: {r}")
    print(f"  summary: {out / 'summary.json'}")
    return 1 if crashes else 0


def run_atheris(args) -> int:
    """libFuzzer's coverage-guided mutations of the seed files, the loaders instrumented. The first input byte
    picks the format. Stops at the first crash (libFuzzer's way), which is saved under --out."""
    try:
        import atheris
    except ImportError:
        print("fuzz.py: error: --engine atheris needs atheris (pip install atheris); use --engine random",
              file=sys.stderr)
        return 2
    with atheris.instrument_imports():
        import clipgi.scene.loaders
        import clipgi.scene.loaders.gltf
        import clipgi.scene.loaders.obj
        import clipgi.scene.loaders.pbrt
        import clipgi.scene.loaders.ply  # noqa: F401
    import fuzz_cases as fc

    seeds, side = fc.seeds(), fc.side_files()
    names = sorted(seeds)
    corpus = Path(args.out) / "atheris-corpus"
    corpus.mkdir(parents=True, exist_ok=True)
    for k, name in enumerate(names):
        (corpus / f"seed{k}").write_bytes(bytes([k]) + seeds[name])
    state = {"n": 0}

    def one(data: bytes):
        if not data:
            return
        name = names[data[0] % len(names)]
        state["n"] += 1
        outcome = fc.run_case(lambda: fc.load_bytes(name, data[1:], side), seconds=args.time_limit or fc.TIME_LIMIT_S)
        if outcome.crashed:
            _save(Path(args.out), state["n"], name, data[1:], outcome.detail, f"atheris case {state['n']}")
            raise RuntimeError(f"crash in {name}: {outcome.detail.splitlines()[0]}")

    atheris.Setup([sys.argv[0], f"-runs={args.cases}", f"-seed={args.seed or 1}", "-rss_limit_mb=2048",
                   f"-timeout={int(args.time_limit or fc.TIME_LIMIT_S) + 5}", str(corpus)], one)
    atheris.Fuzz()  # exits the process: 0 after -runs inputs without a crash
    return 0


def replay(args) -> int:
    import traceback

    import fuzz_cases as fc

    if args.replay_scene is not None:
        fn = lambda: fc.scene_case(args.replay_scene)
    else:
        p = Path(args.replay)
        name = p.suffix.lower()
        fn = lambda: fc.load_bytes(name, p.read_bytes(), fc.side_files(), gi_frames=2)
    try:
        print(fn())
    except Exception:  # noqa: BLE001 - show it whole
        traceback.print_exc()
        return 1
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.replay or args.replay_scene is not None:
        return replay(args)
    _check(args)
    return run_atheris(args) if args.engine == "atheris" else run_random(args)


if __name__ == "__main__":
    sys.exit(main())
