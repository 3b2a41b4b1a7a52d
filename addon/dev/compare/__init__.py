"""``c3rc compare``: C3RC against a converged Cycles reference, and error against run time.

Modules, one job each:
- ``deps``: lazy imports of the dev-only metric and plotting packages (never imported by ``register()``).
- ``scene_state``: temporary edits of the open file (materials, world, render settings), undone exactly.
- ``passes``: Cycles/EEVEE renders read back as float arrays: beauty and position-coded geometry.
- ``metrics``: FLIP, PSNR, SSIM inside the reflector mask; geometric error, holes, spurious points.
- ``sweep``: the methods and parameter sweeps timed on the same view (error against run time).
- ``report``: PNG error maps, JSON, CSV, report.md, self-contained report.html, the Pareto plot.
- ``pipeline``: runs the whole comparison for ``compare_cmd``.
"""
