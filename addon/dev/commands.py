"""``c3rc stability`` and ``c3rc bench``: the numeric core's reports (numpy only, no bpy needed)."""

from __future__ import annotations

import argparse

from ..cli.outputs import OutputSet


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "stability", help="numerical stability over stiff and extreme cases (exit 1 if the bar fails)"
    )
    p.add_argument("--json", help="write the rows as JSON here")
    p.add_argument("--markdown", help="write the Markdown report here")
    p.add_argument("--pairs", type=int, default=4000, help="pairs per case and dtype (default 4000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--gpu", action="store_true", help="add a column for the shader's solver (needs Blender's GPU module)"
    )
    p.add_argument(
        "--no-alhazen", action="store_true", help="skip the sphere-mirror (Alhazen) pixel-error table"
    )
    p.add_argument("--alhazen-json", help="write the sphere-mirror pixel-error table as JSON here")
    p.set_defaults(func=run_stability)

    b = sub.add_parser(
        "bench", help="benchmarks: kd-tree (Table 1), projection, culling, rendering (Table 2)"
    )
    b.add_argument("--json", help="write all rows as JSON here")
    b.add_argument("--markdown", help="write the Markdown report (docs/BENCHMARKS.md) here")
    b.add_argument(
        "--data", default=None, help="folder with teapot.obj and stanford-bunny.obj (default ../shared/data)"
    )
    b.add_argument("--repeats", type=int, default=5, help="repetitions per measurement; medians are reported")
    b.add_argument("--quick", action="store_true", help="small sizes only (a smoke run, not for the docs)")
    b.add_argument("--no-gpu", action="store_true", help="skip the rendering and Cycles rows")
    b.set_defaults(func=run_bench)


def run_stability(args: argparse.Namespace) -> int:
    from . import stability

    if args.pairs < 1:
        from ..cli.main import CLIError

        raise CLIError("--pairs must be at least 1")
    outs = OutputSet()  # checked before the run, written together after it
    outs.add(args.json, "--json")
    outs.add(args.markdown, "--markdown")
    outs.add(args.alhazen_json if not args.no_alhazen else None, "--alhazen-json")
    dtypes = ("float32", "float64")
    if args.gpu:
        from ..gpu.init import GPUUnavailableError, ensure_gpu

        try:
            ensure_gpu()
        except GPUUnavailableError as exc:
            raise CLIError(f"--gpu needs a GPU: {exc}") from exc
        dtypes += ("gpu",)
    rows = stability.run_stability(n_pairs=args.pairs, seed=args.seed, dtypes=dtypes)
    table = None if args.no_alhazen else stability.alhazen_table()
    failures = stability.check_bar(rows)
    report = stability.format_report(rows, table)
    with outs:
        if args.json:
            outs.write_json(args.json, rows)  # a list: one row per case and dtype
        if args.alhazen_json and table is not None:
            outs.write_json(args.alhazen_json, table)
        if args.markdown:
            outs.write_text(args.markdown, report)
    for line in failures:
        print(f"bar missed: {line}")
    print(report)
    return 1 if failures else 0


def run_bench(args: argparse.Namespace) -> int:
    from . import bench

    return bench.main(args)
