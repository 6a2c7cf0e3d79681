"""Turning a bench result into the target table, text tables, a plot and the README's performance section."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README_BEGIN, README_END = "<!-- performance:begin -->", "<!-- performance:end -->"
README_PLOT = "docs/images/perf_frame_time.png"
LABELS = {"movement": "movement amortized", "feedback": "scene feedback", "irradiance_update": "irradiance update",
          "update": "**GI update** (sum)", "gbuffer": "rasterization (GI g-buffer)",
          "lighting": "lighting (irradiance per pixel)", "shading": "shading (raster + direct + compose)"}


def _f(x, fmt="{:.1f}"):
    return "–" if x is None else fmt.format(x)


def _village(res, q):
    return next((b for b in res.get("breakdown", []) if b["scene"] == "village" and b["quality"] == q), None)


def summary(res) -> list[dict]:
    """One row per target: name, measured, target, met (None: not measured), what limits it."""
    t = res["targets"]
    rows = []
    for q, lim in t["update_ms"].items():
        b = _village(res, q)
        if b is None:
            rows.append({"target": f"GI update at {q}, village median", "measured": None,
                         "goal": f"<= {lim:g} ms", "met": None, "limit": "not measured"})
            continue
        med = b["passes"]["update"]["median"]
        parts = {p: b["passes"][p]["median"] or 0.0 for p in ("movement", "feedback", "irradiance_update")}
        worst = max(parts, key=parts.get)
        rows.append({"target": f"GI update at {q}, village median", "measured": f"{med:.1f} ms",
                     "goal": f"<= {lim:g} ms", "met": med <= lim,
                     "limit": f"largest pass: {LABELS[worst]} {parts[worst]:.1f} ms; "
                              f"{b['rays_per_frame']['median'] or 0:,.0f} probe rays/frame at "
                              f"{b['probe_rays_per_second'] / 1e6:.1f} Mrays/s"})
    mem = res.get("memory", {}).get("village", {}).get("medium")
    # the seed's "~31 MB" is read as MiB (GPU sizes; 2^20 bytes), and both units are shown
    rows.append({"target": "GI memory at medium", "measured": None if mem is None else
                 f"{mem['MiB_total']:.2f} MiB ({mem['MB']['total']:.1f} MB)",
                 "goal": f"<= {t['memory_MB_medium']:g} MiB",
                 "met": None if mem is None else mem["MiB_total"] <= t["memory_MB_medium"],
                 "limit": "" if mem is None else
                 f"scene representation {mem['MB']['scene representation']:.1f} MB; "
                 + ("within" if mem["MB"]["total"] <= t["memory_MB_medium"] else "over")
                 + f" {t['memory_MB_medium']:g} in decimal MB too"})
    rr = [r for r in res.get("rays", []) if r.get("ratio") is not None]
    r = next((x for x in rr if x["scene"] == "village" and x["quality"] == "medium"), rr[0] if rr else None)
    rows.append({"target": "voxel tracer rays/s vs Embree (same rays, threads)",
                 "measured": None if r is None else f"{r['ratio']:.2f}x ({r['voxel_mrays_s']:.1f} vs "
                                                    f"{r['embree_mrays_s']:.1f} Mrays/s, {r['scene']})",
                 "goal": f">= {t['rays_ratio']:g}x", "met": None if r is None else r["ratio"] >= t["rays_ratio"],
                 "limit": "" if r is None else "DDA steps per ray (every voxel visited, coarse cascades beyond)"})
    ff = res.get("first_frame") or {}
    warm = ff.get("warm") or {"error": "not measured"}
    if "total_s" in warm:
        rows.append({"target": "first frame, warm numba cache", "measured": f"{warm['total_s']:.1f} s",
                     "goal": f"<= {t['first_frame_warm_s']:g} s", "met": warm["total_s"] <= t["first_frame_warm_s"],
                     "limit": f"teleport update {warm['update_s']:.1f} s, import {warm['import_s']:.1f} s, "
                              f"render {warm['render_s']:.1f} s"})
    else:
        rows.append({"target": "first frame, warm numba cache", "measured": None,
                     "goal": f"<= {t['first_frame_warm_s']:g} s", "met": None, "limit": warm.get("error", "")[-200:]})
    m = res.get("mitsuba") or {}
    if m.get("ratio") is not None:
        reached = m["mitsuba_reached"]
        rows.append({"target": "converged clipgi frame vs Mitsuba 3 to the same error",
                     "measured": f"{m['ratio']:.2g}x ({m['clipgi_frame_s'] * 1e3:.0f} ms vs {reached['s']:.2f} s "
                                 f"at {reached['spp']} spp)",
                     "goal": f">= {t['mitsuba_ratio']:g}x", "met": m["ratio"] >= t["mitsuba_ratio"],
                     "limit": f"clipgi relMSE {m['clipgi_rel_mse']:.3f} is reached by Mitsuba at {reached['spp']} spp"
                              + (" (its minimum: the ratio is an upper bound)" if reached["spp"] == 1 else "")})
    else:
        rows.append({"target": "converged clipgi frame vs Mitsuba 3 to the same error", "measured": None,
                     "goal": f">= {t['mitsuba_ratio']:g}x", "met": None,
                     "limit": m.get("skipped", "Mitsuba never reached clipgi's error within max_spp")})
    return rows


def _met(x):
    return "–" if x is None else ("yes" if x else "**no**")


def paired_table(paired: list[dict]) -> list[str]:
    """The paired section's markdown rows: one per quality, one column per variant (median ms / median ratio)."""
    # a quality leaves out a variant whose config is its default (exact hits at medium): the union of names
    names = list(dict.fromkeys(n for p in paired for n in p["variants"]))
    lines = ["| GI update, paired in one process (village), median ms / median ratio to the first | "
             + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for p in paired:
        v = p["variants"]
        lines.append(f"| {p['quality']} ({p['frames']} frames) | " + " | ".join(
            f"{v[n]['median_ms']:.1f} ms / {v[n]['ratio_median']:.2f}x" if n in v else "= default"
            for n in names) + " |")
    return lines

def markdown(res) -> str:
    lines = []
    lines.append("| target | measured | goal | met | what limits it |")
    lines.append("|---|---|---|---|---|")
    for r in res["summary"]:
        lines.append(f"| {r['target']} | {_f(r['measured'], '{}')} | {r['goal']} | {_met(r['met'])} | {r['limit']} |")
    br = res.get("breakdown", [])
    if br:
        lines.append("")
        head = " | ".join(f"{b['scene']} {b['quality']}" for b in br)
        lines.append(f"| ms per frame, median / p95 | {head} |")
        lines.append("|---|" + "---|" * len(br))
        for p in ("movement", "feedback", "irradiance_update", "update", "gbuffer", "lighting", "shading"):
            cells = " | ".join(f"{_f(b['passes'][p]['median'])} / {_f(b['passes'][p]['p95'])}" for b in br)
            lines.append(f"| {LABELS[p]} | {cells} |")
        lines.append("| probe rays per frame (median) | " + " | ".join(
            f"{b['rays_per_frame']['median'] or 0:,.0f}" for b in br) + " |")
        lines.append("| first frame (teleport update), ms | " + " | ".join(
            f"{b['first_frame_ms']['update']:,.0f}" for b in br) + " |")
    rays = res.get("rays", [])
    if rays:
        lines.append("")
        lines.append("| rays/s, same probe rays and threads | rays | voxel tracer | Embree | ratio |")
        lines.append("|---|---|---|---|---|")
        for r in rays:
            lines.append(f"| {r['scene']} {r['quality']} ({r['threads']} threads, {r.get('triangles', 0):,} triangles) "
                         f"| {r['rays']:,} | {_f(r.get('voxel_mrays_s'), '{:.2f} M')} "
                         f"| {_f(r.get('embree_mrays_s'), '{:.2f} M')} | {_f(r.get('ratio'), '{:.2f}x')} |")
    mem = res.get("memory", {}).get("village", {})
    if mem:
        lines.append("")
        qs = list(mem)
        lines.append("| memory (MB) | " + " | ".join(qs) + " | seed |")
        lines.append("|---|" + "---|" * (len(qs) + 1))
        for k in ("irradiance map", "scene representation", "temporal buffers", "total"):
            seed = mem[qs[0]]["seed_MB"][k]
            lines.append(f"| {k} | " + " | ".join(f"{mem[q]['MB'][k]:.2f}" for q in qs)
                         + f" | {'< ' if k == 'temporal buffers' else ''}{seed:g} |")
    ff = res.get("first_frame")
    if ff:
        lines.append("")
        lines.append("| first frame (fresh process, village " + ff["quality"] + ") | import | scene + GI | update "
                     "(teleport) | render | total |")
        lines.append("|---|---|---|---|---|---|")
        for k in ("cold", "warm"):
            v = ff.get(k)
            if v and "total_s" in v:
                lines.append(f"| {k} numba cache | {v['import_s']:.1f} s | {v['scene_s']:.1f} s | {v['update_s']:.1f} s "
                             f"| {v['render_s']:.1f} s | {v['total_s']:.1f} s |")
    m = res.get("mitsuba") or {}
    if m.get("mitsuba"):
        lines.append("")
        lines.append(f"Mitsuba 3 ({m.get('mitsuba_variant', '?')}) on the Cornell box {m['size'][0]}x{m['size'][1]}, "
                     f"relMSE vs {m['reference_spp']} spp ({m['metric']}): clipgi {m['quality']} after "
                     f"{m['frames']} frames {m['clipgi_rel_mse']:.4f} at {m['clipgi_frame_s'] * 1e3:.0f} ms per frame "
                     f"({m['clipgi_from_scratch_s']:.1f} s from scratch); Mitsuba "
                     + ", ".join(f"{x['spp']} spp {x['rel_mse']:.4f} in {x['s']:.2f} s" for x in m["mitsuba"]) + ".")
    paired = res.get("paired") or []
    if paired:
        lines.append("")
        lines.extend(paired_table(paired))
    fp = res.get("frame_pipeline") or []
    if fp:
        lines.append("")
        lines.append("| displayed frame (g-buffer + lighting + compose), village, paired in one process | NumPy "
                     "pipeline | GPU pipeline (ratio) | GPU, half-res lighting (ratio) | GPU without GI: the floor "
                     "(ratio) | GPU + shadow cache, full / half-res lighting (ratio) | display rate NumPy / GPU / "
                     "GPU half-res + shadow cache | GI update (rate) | GPU texture sync |")
        lines.append("|---|---|---|---|---|---|---|---|---|")
        for p in fp:
            lines.append(f"| {p['quality']} {p['size'][0]}x{p['size'][1]} ({p['frames']} frames) | "
                         f"{p['numpy_ms']:.1f} ms | {p['gpu_ms']:.1f} ms ({p['ratio_median']:.2f}x) | "
                         f"{p['gpu_half_ms']:.1f} ms ({p['ratio_half_median']:.2f}x) | "
                         f"{p['no_gi_ms']:.1f} ms ({p['ratio_floor_median']:.2f}x) | "
                         f"{p['gpu_cached_ms']:.1f} ({p['ratio_gpu_cached_median']:.2f}x) / "
                         f"{p['gpu_half_cached_ms']:.1f} ms ({p['ratio_gpu_half_cached_median']:.2f}x); cascades "
                         f"re-rendered on {100 * (p['shadow_redraw_frames'] or 0):.0f} % of frames | "
                         f"{p['display_fps_numpy']:.1f} / {p['display_fps_gpu']:.1f} / "
                         f"{1e3 / p['gpu_half_cached_ms']:.1f} frames/s | "
                         f"{p['gi_update_ms']:.1f} ms ({p['gi_update_fps']:.1f}/s) | "
                         f"{p['gpu_sync_ms']:.2f} ms, {p['gpu_sync_KiB']:.0f} KiB |")
        lines.append("")
        lines.append("| against the NumPy pipeline as before culling / terrain LOD / PCF early-out / pixel masks / lean "
                     "g-buffer | that NumPy | "
                     "NumPy now | GPU | GPU half-res | GPU + shadow cache | GPU half-res + shadow cache |")
        lines.append("|---|---|---|---|---|---|---|")
        for p in fp:
            if "numpy_today_ms" not in p:
                continue
            lines.append(f"| {p['quality']} {p['size'][0]}x{p['size'][1]} | {p['numpy_today_ms']:.1f} ms | "
                         + " | ".join(f"{p['ratio_' + k + '_vs_today']:.2f}x" for k in
                                      ("numpy", "gpu", "gpu_half", "gpu_cached", "gpu_half_cached")) + " |")
        goal = (res.get("targets") or {}).get("frame_pipeline_ratio", 5.0)
        for p in fp:
            if "numpy_today_ms" not in p:
                continue
            best = p["ratio_gpu_half_cached_vs_today"]
            lines.append("")
            lines.append(f"Issue 15, the displayed frame >= {goal:g}x faster than the NumPy pipeline before "
                         f"({p['quality']} {p['size'][0]}x{p['size'][1]}, paired): GPU half-res + shadow cache "
                         f"{best:.2f}x vs the {goal:g}x target: " + ("met." if best >= goal else "**not met**."))
    dyn = res.get("dynamics") or {}
    if dyn.get("wall") and dyn.get("sun"):
        w, su = dyn["wall"], dyn["sun"]

        def n(x):
            return f"> {w['frames']}" if x is None else str(x)

        lines.append("")
        lines.append(f"| dynamics ({w['quality']}, compact clipmaps) | frames to 90 % of the new value | at the "
                     f"end of {w['frames']} frames | GI update ms: before / edit frames |")
        lines.append("|---|---|---|---|")
        lines.append(f"| sun-facing wall blown out of the closed sunlit room | {n(w['frames_to_open'])} | "
                     f"{100 * (w['open_fraction_at_end'] or 0):.0f} % of {w['open_E']:.2f} W/m^2 | "
                     f"{w['update_ms_before']:.0f} / {w['update_ms_edit_open']:.0f} |")
        lines.append(f"| the wall built back | {n(w['frames_to_closed'])} | "
                     f"{100 * w['closed_residual_at_end']:.0f} % of the step left | "
                     f"{w['update_ms_before']:.0f} / {w['update_ms_edit_close']:.0f} |")
        lines.append(f"| sun 30 -> 60 degrees, open ground (E down) | {n(su['frames_to_new'])} | "
                     f"{100 * su['end_error']:+.1f} % from analytic | - / {su['update_ms_after']:.0f} |")
    lt = res.get("lights") or {}
    if lt.get("rows"):
        lines.append("")
        lines.append(f"| village at night ({lt['quality']}, {lt['size'][0]}x{lt['size'][1]}, walking) | GI update "
                     "median / p95 ms | movement median ms | direct-light pass ms (clustered) | lights per "
                     "grid cell (mean) |")
        lines.append("|---|---|---|---|---|")
        for r in lt["rows"]:
            d = "n/a (no GL)" if r["direct_ms"] is None else f"{r['direct_ms']:.2f}"
            if r.get("direct_ms_unbinned") is not None:
                d += f" (every light per pixel: {r['direct_ms_unbinned']:.2f})"
            lines.append(f"| {r['lights']} lights | {r['update_ms_median']:.1f} / {r['update_ms_p95']:.1f} | "
                         f"{r['movement_ms_median']:.1f} | {d} | {r['mean_candidates']:.1f} |")
        if lt.get("update_ratio") is not None:
            pf = lt.get("update_ratio_per_frame_median")
            lines.append(f"| GI update, {lt['counts'][-1]} / {lt['counts'][0]} lights | "
                         f"{lt['update_ratio']:.2f}x (target <= 3x)"
                         + ("" if pf is None else f"; per-frame ratio, median {pf:.2f}x") + " | | | |")
    lines += _world_lines(res.get("world") or {})
    g = res.get("host_gauge_ms") or []
    if g:
        lines.append("")
        lines.append(f"Host gauge (clipgi.bench.gauge: a fixed 2-thread workload no clipgi change touches, best of 3; "
                     f"higher = busier host), {len(g)} readings before, between and after the sections: min "
                     f"{min(g):.1f}, median {float(np.median(g)):.1f}, max {max(g):.1f} ms.")
    for e in res.get("errors", []):
        lines.append("")
        lines.append(f"(bench section {e['section']} failed: {e['error']})")
    return "\n".join(lines)


def _world_lines(wd) -> list[str]:
    """The world section's tables (clipgi.bench.world)."""
    if not wd or "build" not in wd:
        return [] if not wd.get("skipped") else ["", f"(world section skipped: {wd['skipped']})"]
    b = wd["build"]
    out = ["", "| 64 km² world (Puget Sound, 8 km x 8 km) | value | target |", "|---|---|---|"]
    out.append(f"| build, {b['objects']:,} objects ({b['instances']:,} copies in {b['instance_sets']} instance sets) "
               f"| {b['build_s']:.1f} s (+ {b['import_s']:.1f} s import) | <= {b['targets']['build_s']:.0f} s |")
    out.append(f"| peak resident memory of the build process | {b['peak_rss_MB']:.0f} MB | "
               f"<= {b['targets']['peak_rss_MB']:.0f} MB |")
    for name in ("drive", "walk"):
        d = wd.get(name)
        if not d:
            continue
        ms = d["ms"]
        out.append(f"| {name}: {d['metres']:.0f} m at {d['speed_kmh']:.0f} km/h, {d['frames']} frames, "
                   f"{d['quality']}: movement ms median / p95 | {_f(ms['movement']['median'])} / "
                   f"{_f(ms['movement']['p95'])} | - |")
        out.append(f"| {name}: GI update ms median / p95 (g-buffer apart: {_f(ms['gbuffer']['median'])} / "
                   f"{_f(ms['gbuffer']['p95'])}) | {_f(ms['update']['median'])} / {_f(ms['update']['p95'])} | - |")
        out.append(f"| {name}: GI memory, start -> end | {d['memory_start']['total']:,} -> "
                   f"{d['memory_end']['total']:,} B | the same |")
        out.append(f"| {name}: longest run of a probe in view never computed | {d['never_computed_longest_run']} "
                   f"frames ({d['never_computed_over_limit']} probe slots over {d['never_computed_limit']}) | "
                   f"<= {d['never_computed_limit']} frames |")
        out.append(f"| {name}: longest run of a probe in view only copied, in free space (the seed's slow free "
                   f"queue) | {d.get('copied_free_longest_run', '–')} frames | - |")
    return out


def text(res) -> str:
    return "\n" + markdown(res) + f"\n\n(bench wall time {res.get('wall_s', 0):.0f} s)"


def plot(res, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    br = [b for b in res["breakdown"] if b["scene"] == "village"] or res["breakdown"]
    fig, ax = plt.subplots(figsize=(6.4, 3.0), dpi=100)
    for b in br:
        y = b["per_frame"]["update"][1:]
        ax.plot(range(1, len(y) + 1), y, lw=1.2, label=f"GI update, {b['scene']} {b['quality']}")
        lim = res["targets"]["update_ms"].get(b["quality"])
        if lim:
            ax.axhline(lim, ls="--", lw=0.8, color=ax.lines[-1].get_color())
    ax.set_xlabel("frame of the fly-through (frame 0, the teleport, left out)")
    ax.set_ylabel("ms")
    ax.set_yscale("log")
    ax.set_title("clipgi GI update per frame (dashed: target), 2-core CPU", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def update_readme(path, res) -> None:
    p = Path(path)
    s = p.read_text()
    body = (f"{README_BEGIN}\n`clipgi bench --readme README.md` (this section and `{README_PLOT}`; "
            f"{res['settings']['frames']} frames per fly-through at {res['settings']['size'][0]}x"
            f"{res['settings']['size'][1]}, {res['machine']['cpus']} CPU cores, no GPU, "
            f"{res['machine']['platform']}). Medians in one run; benchmarks are not tests.\n\n"
            + markdown(res) + f"\n\n![GI update per frame along the village fly-through]({README_PLOT})\n"
            + README_END)
    if README_BEGIN in s and README_END in s:
        s = re.sub(re.escape(README_BEGIN) + r".*?" + re.escape(README_END), lambda _: body, s, flags=re.DOTALL)
    else:
        s = s.rstrip("\n") + "\n\n" + body + "\n"
    p.write_text(s)
