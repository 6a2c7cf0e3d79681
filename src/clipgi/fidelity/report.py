"""Reports of fidelity results: the text / markdown table, side-by-side PNGs, error heat maps, error against
frame plots (matplotlib, Agg backend) and the README's Fidelity section (between marker comments)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from . import metrics
from .compare import LABELS, LeakResult, SceneResult

BEGIN, END = "<!-- fidelity:begin -->", "<!-- fidelity:end -->"
BASELINES = ("no_gi", "single_bounce")


def _pct(x) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.1f} %"


def _num(x, fmt="{:.3f}") -> str:
    return "—" if x is None or not math.isfinite(x) else fmt.format(x)


def _ms(x) -> str:
    return "—" if x is None else f"{x:.0f}"


def beats_baselines(result: SceneResult, method: str = "medium") -> bool | None:
    """Whether ``method``'s irradiance error is below every baseline's (None when not all were run)."""
    m = result.method(method)
    base = [result.method(b) for b in BASELINES]
    if m is None or any(b is None for b in base) or not math.isfinite(m.irradiance_error):
        return None
    return all(m.irradiance_error < b.irradiance_error for b in base)


def table_rows(results: list[SceneResult]) -> list[list[str]]:
    """Rows (strings) of the main table: header first."""
    rows = [["scene", "method", "irradiance error", "E / E_ref", "image relMSE", "SSIM", "ms / frame", "time (s)"]]
    for r in results:
        first = True
        for m in r.methods:
            rows.append([r.label if first else "", m.label, _pct(m.irradiance_error), _num(m.irradiance_ratio, "{:.2f}"),
                         _num(m.image_rel_mse),
                         _num(m.ssim), _ms(m.ms_per_frame), f"{m.seconds:.0f}"])
            first = False
        if r.reference is not None:
            ref = r.reference
            rows.append(["" if r.methods else r.label,
                         f"{LABELS['reference']} ({ref.irradiance_spp} spp points, {ref.image_spp} spp image)",
                         f"noise {_pct(ref.noise)}", "1", "—", "—", "—",
                         f"{ref.seconds:.0f}" + (" (cached)" if ref.cached else "")])
    return rows


def _text(rows: list[list[str]]) -> str:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _markdown(rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in rows[1:]]
    return "\n".join(out)


def tungsten_rows(results: list[SceneResult]) -> list[list[str]]:
    rows = [["scene", "image", "relMSE vs Tungsten", "SSIM vs Tungsten"]]
    for r in results:
        if r.tungsten is None:
            continue
        first = True
        for label, (rel, ss) in r.tungsten.rows.items():
            rows.append([r.label if first else "", label, _num(rel), _num(ss)])
            first = False
    return rows


def leak_rows(leak: LeakResult) -> list[list[str]]:
    rows = [["method", "leak (worst interior / mean exterior irradiance)"]]
    for method, v in leak.rows.items():
        rows.append([LABELS.get(method, method), _pct(v)])
    return rows


def verdict_lines(results: list[SceneResult]) -> list[str]:
    out = []
    for r in results:
        b = beats_baselines(r)
        if b is None:
            continue
        m = r.method("medium")
        base = ", ".join(f"{LABELS[k]} {_pct(r.method(k).irradiance_error)}" for k in BASELINES)
        out.append(f"{r.label}: medium {_pct(m.irradiance_error)} {'beats' if b else 'does NOT beat'} both "
                   f"baselines ({base})")
    return out


def format_table(results: list[SceneResult], leak: LeakResult | None = None, markdown: bool = False) -> str:
    """The whole report as text (terminal) or markdown (README)."""
    fmt = _markdown if markdown else _text
    parts = [fmt(table_rows(results))]
    t = tungsten_rows(results)
    if len(t) > 1:
        parts.append(fmt(t))
    if leak is not None:
        parts.append(fmt(leak_rows(leak)))
    v = verdict_lines(results)
    if v:
        parts.append("\n".join(("- " if markdown else "") + line for line in v))
    return "\n\n".join(parts)


# -- images ---------------------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


PANELS = ("no_gi", "single_bounce", "medium")


def shrink_png(path) -> Path:
    """Re-save a matplotlib PNG with a 256-colour adaptive palette: ~3x smaller, so the README's images keep
    the repository light."""
    from PIL import Image

    path = Path(path)
    with Image.open(path) as im:
        small = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    small.save(path, optimize=True)
    return path


def panels(result: SceneResult) -> list[tuple[str, np.ndarray]]:
    out = [(LABELS[m], result.method(m).image) for m in PANELS if result.method(m) is not None]
    if result.reference is not None:
        out.append((f"Mitsuba 3 ({result.reference.image_spp} spp)", result.reference.image))
    if result.tungsten is not None:
        out.append(("Tungsten (full materials)", result.tungsten.image))
    return out


def write_side_by_side(result: SceneResult, path, heatmap: bool = True) -> Path:
    """One PNG: the no-GI / single-bounce / medium renders, Mitsuba (and Tungsten) at the reference's
    exposure, and (``heatmap``) the relative error of medium against Mitsuba."""
    from ..render.tonemap import auto_exposure

    plt = _plt()
    items = panels(result)
    exposure = auto_exposure(result.reference.image) if result.reference is not None else None
    med = result.method("medium")
    with_heat = heatmap and result.reference is not None and med is not None
    n = len(items) + with_heat
    aspect = result.height / result.width
    fig, axes = plt.subplots(1, n, figsize=(1.9 * n, 1.9 * aspect + 0.35), dpi=100, squeeze=False)
    for ax, (title, img) in zip(axes[0], items):
        ax.imshow(metrics.display(img, exposure if exposure is not None else auto_exposure(img)))
        ax.set_title(title, fontsize=6)
    if with_heat:
        ax = axes[0][-1]
        im = ax.imshow(metrics.relative_error_map(med.image, result.reference.image), cmap="magma", vmin=0, vmax=1)
        ax.set_title("|medium - Mitsuba| / Mitsuba", fontsize=6)
        cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02)
        cb.ax.tick_params(labelsize=5)
    for ax in axes[0]:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout(pad=0.3)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return shrink_png(path)


def write_heatmap(result: SceneResult, path, method: str = "medium") -> Path:
    """Per-pixel relative error of ``method``'s image against the Mitsuba image (magma, 0 .. 100 %)."""
    plt = _plt()
    m = result.method(method)
    if m is None or result.reference is None:
        raise ValueError(f"no {method} result and reference to draw a heat map of")
    err = metrics.relative_error_map(m.image, result.reference.image)
    aspect = result.height / result.width
    fig, ax = plt.subplots(figsize=(3.2, 3.2 * aspect + 0.3), dpi=100)
    im = ax.imshow(err, cmap="magma", vmin=0, vmax=1)
    ax.set_title(f"{result.label}: |{method} - Mitsuba| / Mitsuba", fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
    fig.tight_layout(pad=0.3)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def _plot_errors(ax, result: SceneResult):
    curves = [100 * np.asarray(m.errors_per_frame) for m in result.methods if m.errors_per_frame]
    top = 1.3 * max([float(c.max()) for c in curves] + [1.0])
    for m in result.methods:
        if m.errors_per_frame:
            ax.plot(np.arange(1, len(m.errors_per_frame) + 1), 100 * np.asarray(m.errors_per_frame), label=m.label,
                    lw=1)
        elif math.isfinite(m.irradiance_error):
            v = 100 * m.irradiance_error
            if v > top:  # far off the GI curves' scale: a note at the top instead of squashing them
                ax.axhline(top, ls="--", lw=0.8, color="grey", label=m.label)
                ax.text(1, top * 0.97, f"{m.label.split(' (')[0]}: {v:.0f} % (off scale)", fontsize=5, va="top")
            else:
                ax.axhline(v, ls="--", lw=0.8, color="grey", label=m.label)
                top = max(top, 1.1 * v)
    if result.reference is not None:
        ax.axhline(100 * result.reference.noise, ls=":", lw=0.8, color="black", label="reference noise")
    ax.set_title(result.label, fontsize=7)
    ax.set_xlabel("frame", fontsize=6)
    ax.set_ylabel("irradiance error (%)", fontsize=6)
    ax.set_ylim(0, top)
    ax.tick_params(labelsize=5)


def write_error_plot(results: list[SceneResult], path) -> Path:
    """Mean relative irradiance error against frame number, one panel per scene."""
    plt = _plt()
    n = len(results)
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2.3 * cols, 1.9 * rows + 0.4), dpi=100, squeeze=False)
    for ax, r in zip(axes.flat, results):
        _plot_errors(ax, r)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4), fontsize=6, frameon=False)
    fig.tight_layout(pad=0.4, rect=(0, 0.08 if rows > 1 else 0.14, 1, 1))
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return shrink_png(path)


def write_scene_files(result: SceneResult, out_dir, side_by_side_only: bool = False) -> dict:
    """side-by-side, heat map and error plot of one scene under ``out_dir``; returns kind -> path.
    ``side_by_side_only``: just the side-by-side (which has the heat map as its last panel; for the README)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    if result.reference is not None:
        files["side_by_side"] = write_side_by_side(result, out / f"{result.name}_side_by_side.png")
        if side_by_side_only:
            return files
        if result.method("medium") is not None:
            files["heatmap"] = write_heatmap(result, out / f"{result.name}_heatmap.png")
        files["error_plot"] = write_error_plot([result], out / f"{result.name}_error_vs_frame.png")
    return files


# -- README ---------------------------------------------------------------------------------------------

def replace_between_markers(text: str, body: str) -> str:
    """``text`` with everything between the fidelity markers replaced by ``body`` (markers kept)."""
    pattern = re.compile(re.escape(BEGIN) + r".*?" + re.escape(END), re.DOTALL)
    if len(pattern.findall(text)) != 1:
        raise ValueError(f"expected exactly one {BEGIN} ... {END} block")
    return pattern.sub(lambda _: f"{BEGIN}\n{body.strip()}\n{END}", text)


def readme_section(results: list[SceneResult], leak: LeakResult | None, image_dir: str, *, command: str,
                   wall_seconds: float, notes: str = "") -> str:
    """The generated part of the README's Fidelity section."""
    lines = [(f"Generated by `{command}` in {wall_seconds / 60:.1f} min on a 2-core CPU (no GPU), while other "
              "jobs shared it; references come from the disk cache when present (the time column then shows the "
              "time it took when computed)."), ""]
    lines.append(format_table(results, leak, markdown=True))
    if notes:
        lines += ["", notes.strip()]
    lines += ["", "Error against frame number (mean relative irradiance error at the sample points):", "",
              f"![irradiance error against frame]({image_dir}/error_vs_frame.png)", ""]
    for r in results:
        if r.reference is None:
            continue
        lines += [f"**{r.label}** — {r.note} ({r.width}x{r.height}, {r.points} points, {r.frames} frames)", "",
                  f"![{r.label}]({image_dir}/{r.name}_side_by_side.png)", ""]
    return "\n".join(lines)


def update_readme(path, body: str) -> Path:
    path = Path(path)
    path.write_text(replace_between_markers(path.read_text(), body))
    return path
