"""``c3rc compare``: C3RC against a converged Cycles reference, and error against run time."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cli.main import CLIError
from ..cli.render import add_selection_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare C3RC with a converged Cycles reference; error maps, metrics, error against time",
        description="Render a converged Cycles reference and the C3RC frame of the same view, score C3RC "
        "inside the reflector mask (FLIP, PSNR, SSIM, geometric error, holes, spurious points) and, with "
        "--sweep, time C3RC parameter sweeps, environment-map-only, EEVEE and Cycles at 1, 2, 4, ... spp. "
        "Writes PNGs, metrics.json/csv, sweep.csv, error_vs_time.png, report.md and report.html into --out. "
        "Without --resolution the frame keeps the scene's aspect ratio with its longest side 256 px. "
        "The .blend is never saved. Needs the dev packages matplotlib, scikit-image, flip-evaluator.",
    )
    p.add_argument("scene", help="the .blend file (opened read-only: it is never saved)")
    add_selection_args(p)
    p.add_argument("--out", default="out/compare", help="folder for the report (default: out/compare)")
    p.add_argument("--samples", type=int, default=256, help="Cycles samples of the reference (default 256)")
    p.add_argument(
        "--sweep",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run the error-against-time study (default: on)",
    )
    p.add_argument(
        "--eevee",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="EEVEE (ray tracing + sphere probe) in the sweep: about 40 s more on llvmpipe, mostly shader "
        "compilation (default: on, off with --quick)",
    )
    p.add_argument("--quick", action="store_true", help="a small sweep (tests, smoke runs)")
    p.add_argument(
        "--exact-glossy",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="every Cycles render with Filter Glossy 0 (default: on). The scene's Filter Glossy (Blender's "
        "default 1) blurs mirrors after a diffuse bounce to cut noise, lighting what an exact mirror does "
        "not; --no-exact-glossy keeps the scene's value",
    )
    p.set_defaults(func=run_compare)


def _names(text: str | None) -> list[str] | None:
    return [n.strip() for n in text.split(",") if n.strip()] if text else None


def run_compare(args: argparse.Namespace) -> int:
    from ..cli.outputs import check_folder
    from .compare import pipeline

    if not Path(args.scene).is_file():
        raise CLIError(f"no such file: {args.scene}")
    check_folder(args.out, "--out", [args.scene])  # before minutes of rendering
    s = pipeline.run(
        args.scene,
        Path(args.out),
        camera=args.camera,
        reflectors=_names(args.reflectors),
        diffuse=_names(args.diffuse),
        resolution=args.resolution,
        samples=args.samples,
        do_sweep=args.sweep,
        eevee=(not args.quick) if args.eevee is None else args.eevee,
        quick=args.quick,
        exact_glossy=args.exact_glossy,
    )
    c = s["c3rc"]
    print(
        f"wrote {args.out}/report.html: C3RC {c['frame_s'] * 1000:.0f} ms, geometric error median "
        f"{c['geom_err_px_median']:.2f} px (p95 {c['geom_err_px_p95']:.2f}), holes {c['hole_rate']:.1%}, "
        f"FLIP {c['flip']:.3f}"
        + (f"; goal {'holds' if s['goal']['holds'] else 'does not hold'}" if s["goal"] else "")
    )
    return 0
