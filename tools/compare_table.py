"""The examples against Cycles in one table: ``make compare-examples`` writes docs/COMPARE.md from the
``c3rc compare --quick --no-eevee`` reports it made (one folder per scene, each with metrics.json)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

COLUMNS = [
    ("scene", None),
    ("C3RC FLIP", "flip"),
    ("LOD off FLIP", None),
    ("environment only FLIP", None),
    ("Cycles 1 spp FLIP", None),
    ("C3RC / environment", None),
    ("C3RC / Cycles 1 spp", None),
    ("median px", "geom_err_px_median"),
    ("holes", "hole_rate"),
    ("spurious", "spurious_rate"),
    ("mirror sees itself, C3RC shows an object", "reflector_occluded_shown_rate"),
    ("mirror sees itself, C3RC shows anything else", "reflector_occluded_wrong_rate"),
    ("of those, nowhere in the pixel's area", "reflector_occluded_unseen_rate"),
    ("self-reflection off FLIP", None),
    ("C3RC frame ms", None),
    ("Cycles 1 spp ms", None),
]


def _fmt(x: object) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.3f}" if abs(x) < 10 else f"{x:,.0f}"
    return str(x)


def row(report: dict) -> list[str]:
    by = {(r["method"], r["label"]): r for r in report["sweep"]}
    c3rc, env = by.get(("C3RC", "scene settings")), by.get(("env", "environment only"))
    cyc, lod_off = by.get(("Cycles", "1 spp")), by.get(("C3RC", "LOD off"))
    one_bounce = by.get(("C3RC", "self-reflection off"))
    if c3rc is None:
        raise SystemExit(f"{report.get('scene')}: no 'scene settings' row (run compare with its sweep)")
    ratio = lambda a, b: a["flip"] / b["flip"] if a and b and b["flip"] else None  # noqa: E731
    values = {
        "scene": Path(str(report.get("scene", "?"))).stem,
        "LOD off FLIP": lod_off["flip"] if lod_off else None,
        "self-reflection off FLIP": one_bounce["flip"] if one_bounce else None,
        "environment only FLIP": env["flip"] if env else None,
        "Cycles 1 spp FLIP": cyc["flip"] if cyc else None,
        "C3RC / environment": ratio(c3rc, env),
        "C3RC / Cycles 1 spp": ratio(c3rc, cyc),
        "C3RC frame ms": 1000 * c3rc["frame_s"],
        "Cycles 1 spp ms": 1000 * cyc["frame_s"] if cyc else None,
    }
    return [_fmt(values[h] if key is None else c3rc.get(key)) for h, key in COLUMNS]


def glossy(reports: list[dict]) -> str:
    """The Cycles renders' Filter Glossy across the reports, with the scenes' own values."""

    def values(key: str) -> str:
        found = {r.get("reference", {}).get(key) for r in reports}
        return ", ".join(sorted(f"{v:g}" if isinstance(v, float) else "?" for v in found))

    text = f"Filter Glossy {values('filter_glossy')}"
    if values("filter_glossy") == "0":
        scene = values("scene_filter_glossy")
        text += f" (an exact mirror; `c3rc compare --no-exact-glossy` keeps the scene's value, here {scene})"
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("reports", nargs="+", type=Path, help="compare output folders")
    args = parser.parse_args()
    missing = [str(f) for f in args.reports if not (f / "metrics.json").is_file()]
    if missing:
        raise SystemExit(
            f"compare_table: no metrics.json in {', '.join(missing)}: run c3rc compare there first"
        )
    reports = [json.loads((folder / "metrics.json").read_text()) for folder in args.reports]
    first = reports[0]
    lines = [
        "# The examples against Cycles",
        "",
        "Regenerate with `make compare-examples` (`c3rc compare --quick --no-eevee` on every built-in",
        "example, then `tools/compare_table.py`). FLIP inside the reflector mask against a converged Cycles",
        "reference; `median px`, `holes`, `spurious`: the geometry pass (see a report's method notes).",
        f"Every Cycles render (reference and 1 spp) with {glossy(reports)}.",
        f"Blender {first.get('blender', '?')}, GPU: {first.get('gpu', '?')}. One run; times swing 2-3x",
        "between runs on this shared machine.",
        "",
        "| " + " | ".join(h for h, _ in COLUMNS) + " |",
        "|" + "---:|" * len(COLUMNS),
        *("| " + " | ".join(row(r)) + " |" for r in reports),
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print(args.out)


if __name__ == "__main__":
    main()
