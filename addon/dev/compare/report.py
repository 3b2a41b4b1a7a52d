"""Everything ``c3rc compare`` writes into --out: images, metrics.json/csv, sweep.csv, the plot,
report.md and a self-contained report.html (images inlined as base64)."""

from __future__ import annotations

import base64
import csv
import html
import json
import math
from pathlib import Path

import numpy as np

from ...cli.png import write_png
from .deps import require
from .metrics import SEARCH_PX
from .passes import KIND_REFLECTOR, Geometry

METHOD_STYLE = {
    "C3RC": ("tab:blue", "o"),
    "Cycles": ("tab:orange", "s"),
    "EEVEE": ("tab:green", "^"),
    "env": ("tab:gray", "x"),
}
SWEEP_COLUMNS = [
    "method",
    "label",
    "frame_s",
    "cold_s",
    "geom_err_px_median",
    "geom_err_px_p95",
    "geom_err_world_median",
    "geom_err_world_p95",
    "hole_rate",
    "spurious_rate",
    "reflector_occluded_shown_rate",
    "reflector_occluded_wrong_rate",
    "reflector_occluded_unseen_rate",
    "self_reflection_px",
    "self_reflection_spurious_rate",
    "flip",
    "psnr_db",
    "ssim",
    "spp",
    "density_factor",
    "leaf_size",
    "splat_px",
    "reflector_triangles",
    "points",
    "cameras",
]
METRIC_COLUMNS = SWEEP_COLUMNS[SWEEP_COLUMNS.index("frame_s") : SWEEP_COLUMNS.index("ssim") + 1]


def _cmap(name: str, values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    cm = require("matplotlib").colormaps[name]
    return cm(np.clip((values - lo) / max(hi - lo, 1e-12), 0.0, 1.0))


def flip_image(fmap: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """FLIP error (magma, 0..1) inside the reflector mask, black elsewhere."""
    img = _cmap("magma", fmap, 0.0, 1.0)
    img[~mask] = (0.0, 0.0, 0.0, 1.0)
    return img


def geometry_image(ref: Geometry, px_map: np.ndarray, shows: np.ndarray) -> np.ndarray:
    """Screen error in px (viridis, 0..SEARCH_PX+1) where both show a point; holes red, spurious
    points blue, points where the reflected ray meets a reflector orange, other mask pixels grey."""
    img = np.zeros(ref.mask.shape + (4,))
    img[..., 3] = 1.0
    img[ref.mask] = (0.25, 0.25, 0.25, 1.0)
    matched = np.isfinite(px_map)
    img[matched] = _cmap("viridis", px_map[matched], 0.0, SEARCH_PX + 1.0)
    obj = np.isfinite(ref.position[..., 0])
    img[obj & ~shows] = (1.0, 0.0, 0.0, 1.0)
    img[shows & ~obj & (ref.kind != KIND_REFLECTOR)] = (0.1, 0.3, 1.0, 1.0)
    img[shows & (ref.kind == KIND_REFLECTOR)] = (1.0, 0.6, 0.0, 1.0)
    return img


def side_by_side(*images: np.ndarray, gap: int = 4) -> np.ndarray:
    h = max(i.shape[0] for i in images)
    parts = []
    for i, im in enumerate(images):
        rgba = np.ones((h, im.shape[1], 4))
        rgba[: im.shape[0], :, : im.shape[2]] = im
        parts.append(rgba)
        if i < len(images) - 1:
            parts.append(np.ones((h, gap, 4)))
    return np.concatenate(parts, axis=1)


def plot(rows: list[dict], path: Path) -> None:
    """Geometric error (px, median) and FLIP against frame time, each method's Pareto front as a line."""
    from .sweep import pareto

    mpl = require("matplotlib")
    mpl.use("Agg")
    plt = require("matplotlib.pyplot")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for ax, key, title in (
        (axes[0], "geom_err_px_median", "geometric error, median (px)"),
        (axes[1], "flip", "FLIP mean in the reflector mask"),
    ):
        for method, (color, marker) in METHOD_STYLE.items():
            rs = [r for r in rows if r["method"] == method and math.isfinite(r.get(key, math.nan))]
            if not rs:
                continue
            ax.scatter(
                [r["frame_s"] for r in rs],
                [r[key] for r in rs],
                color=color,
                marker=marker,
                label=method,
                alpha=0.8,
            )
            front = pareto(rs, key)
            t_end = max(r["frame_s"] for r in rows)  # a front holds its last error to the right edge
            ax.step(
                [r["frame_s"] for r in front] + [t_end],
                [r[key] for r in front] + [front[-1][key]],
                where="post",
                color=color,
                lw=1,
            )
        if key == "geom_err_px_median":
            ax.axhline(1.0, color="k", ls=":", lw=0.8)
        ax.set_xscale("log")
        ax.set_xlabel("wall time per frame (s)")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return "n/a"
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    return str(v)


def _json_safe(v: object) -> object:
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    return v


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in columns])


def markdown_table(rows: list[dict], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


# The report's table: the sweep's columns up to SSIM, less the two that only the CSV needs.
TABLE_COLUMNS = [
    c
    for c in SWEEP_COLUMNS[: SWEEP_COLUMNS.index("ssim") + 1]
    if c not in ("geom_err_world_p95", "reflector_occluded_shown_rate", "self_reflection_px")
]


def write_all(out: Path, summary: dict, images: dict[str, np.ndarray], rows: list[dict]) -> list[Path]:
    """Write every output file into a staging folder, then move them all into ``out``; returns their paths."""
    from ...cli.outputs import stage_folder

    return stage_folder(out, lambda stage: _write_all(stage, summary, images, rows))


def _write_all(out: Path, summary: dict, images: dict[str, np.ndarray], rows: list[dict]) -> list[Path]:
    written = []
    for name, img in images.items():
        write_png(out / name, img)
        written.append(out / name)
    (out / "metrics.json").write_text(json.dumps(_json_safe({**summary, "sweep": rows}), indent=2) + "\n")
    c3 = summary["c3rc"]
    keys = [k for k in c3 if not isinstance(c3[k], dict | list)]
    write_csv(out / "metrics.csv", [c3], keys)
    written += [out / "metrics.json", out / "metrics.csv"]
    if rows:
        write_csv(out / "sweep.csv", rows, SWEEP_COLUMNS)
        plot(rows, out / "error_vs_time.png")
        written += [out / "sweep.csv", out / "error_vs_time.png"]
    md = markdown(summary, rows, [p.name for p in written if p.suffix == ".png"])
    (out / "report.md").write_text(md)
    (out / "report.html").write_text(to_html(md, out))
    written += [out / "report.md", out / "report.html"]
    return written


def markdown(summary: dict, rows: list[dict], pngs: list[str]) -> str:
    c3, ref, view = summary["c3rc"], summary["reference"], summary["view"]
    lines = [
        f"# C3RC against Cycles: {summary['scene']}",
        "",
        f"View: camera `{view['camera']}`, {view['size'][0]}x{view['size'][1]} px; reflectors "
        f"{', '.join(view['reflectors'])}; diffuse {', '.join(view['diffuse'])}. "
        f"Blender {summary['blender']}, GPU {summary['gpu']}.",
        "",
        f"Reference: Cycles CPU, {ref['samples']} spp, no denoiser, Filter Glossy "
        f"{ref.get('filter_glossy', 0.0):g} (the scene's: {ref.get('scene_filter_glossy', 0.0):g}) "
        f"({ref['beauty_s']:.2f} s); geometry pass "
        f"1 spp, 0.01 px filter, one glossy bounce ({ref['geometry_s']:.2f} s). Reflector mask: "
        f"{c3['mask_px']} px, of which {c3['reference_object_px']} reflect an object and "
        f"{c3['reflector_occluded_px']} reflect another reflector part first.",
        "",
        "## C3RC frame (scene settings)",
        "",
        "| metric | value |",
        "|---|---|",
    ]
    for k in (*METRIC_COLUMNS, "points", "cameras"):
        lines.append(f"| {k} | {_fmt(c3.get(k))} |")
    if c3.get("times_ms"):
        phases = ", ".join(f"{k} {v:.1f}" for k, v in c3["times_ms"].items())
        lines += [
            "",
            "C3RC phases of the timed frame (ms; preprocess: reading the scene; backdrop: Blender's own "
            "drawing of the scene behind the reflections, only with `c3rc render --backdrop blender` (the "
            "renderer draws the diffuse objects itself, within its composite phase); "
            f"outside_renderer: the rest of the command's time): {phases}.",
        ]
    lines += [
        "",
        "![side by side](side_by_side.png)",
        "",
        "Left to right: Cycles reference, C3RC, FLIP error (magma, 0 to 1) in the reflector mask, "
        f"geometric error (viridis, 0 to {SEARCH_PX + 1} px; red: hole, blue: spurious point, orange: "
        "point where the reflected ray meets a reflector first).",
        "",
    ]
    lines += ["## Error against run time", ""]
    if rows:
        g = summary["goal"]
        lines += ["![error against time](error_vs_time.png)", "", markdown_table(rows, TABLE_COLUMNS), ""]
        u = g["under_1px"]
        lines += [
            "### The goal",
            "",
            f"- Lowest geometric error (median px) at equal time: **{_holds(g['geom_err_px_median'])}**"
            + _beaten(g["geom_err_px_median"]),
            f"- Lowest FLIP at equal time: **{_holds(g['flip'])}**" + _beaten(g["flip"]),
            f"- Under 1 px median geometric error: C3RC first at {_fmt(u['c3rc_s'])} s, Cycles at "
            f"{_fmt(u['cycles_s'])} s: **{'holds' if u['holds'] else 'does not hold'}**.",
            f"- Overall: **{'holds' if g['holds'] else 'does not hold'}** on this machine and scene.",
            "",
        ]
    for note in summary.get("notes", []):
        lines.append(f"- {note}")
    lines += ["", "## How the numbers are made", "", *summary.get("method_notes", []), ""]
    return "\n".join(lines)


def _holds(g: dict) -> str:
    return "holds" if g["holds"] else "does not hold"


def _beaten(g: dict) -> str:
    if g["holds"]:
        return "."
    return (
        " (some other frame is as good or better at no more time: "
        + ", ".join(g["c3rc_not_lower_than"])
        + ")."
    )


def to_html(md: str, out: Path) -> str:
    """A small Markdown subset (headings, lists, tables, images, bold, code) -> one HTML page."""
    body, table = [], []

    def inline(text: str) -> str:
        import re

        t = html.escape(text)
        t = re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", t)
        return re.sub(r"`(.+?)`", r"<code>\1</code>", t)

    def flush_table() -> None:
        if table:
            cells = [[c.strip() for c in r.strip("|").split("|")] for r in table if not r.startswith("|---")]
            head = "".join(f"<th>{inline(c)}</th>" for c in cells[0])
            rows = "".join("<tr>" + "".join(f"<td>{inline(c)}</td>" for c in r) + "</tr>" for r in cells[1:])
            body.append(f"<table><tr>{head}</tr>{rows}</table>")
            table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush_table()
        if line.startswith("!["):
            alt, src = line[2:].split("](", 1)
            data = base64.b64encode((out / src.rstrip(")")).read_bytes()).decode()
            body.append(f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>')
        elif line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{inline(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("- "):
            body.append(f"<li>{inline(line[2:])}</li>")
        elif line.strip():
            body.append(f"<p>{inline(line)}</p>")
    flush_table()
    style = (
        "body{font-family:sans-serif;max-width:1200px;margin:2em auto}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}img{max-width:100%;"
        "image-rendering:pixelated}"
    )
    head = f"<meta charset='utf-8'><title>c3rc compare</title><style>{style}</style>"
    return f"<!doctype html><html><head>{head}</head><body>{''.join(body)}</body></html>\n"
