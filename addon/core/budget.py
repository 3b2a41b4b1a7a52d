"""The GPU memory budget of the diffuse point clouds, checked before anything is sampled or uploaded."""

from __future__ import annotations

GPU_BYTES_PER_POINT = 48  # position, colour and normal: three RGBA32F texels


class BudgetError(MemoryError):
    """The diffuse point clouds do not fit the GPU memory budget."""


def check_budget(points: dict[str, int], budget_mb: float) -> None:
    """Raise BudgetError naming the largest objects when ``points`` (per object name) exceed the budget."""
    need = GPU_BYTES_PER_POINT * sum(points.values())
    budget = budget_mb * 2**20
    if need <= budget:
        return
    worst = sorted(points, key=points.get, reverse=True)[:3]
    listed = ", ".join(f"'{n}' {points[n]:,} points" for n in worst)
    raise BudgetError(
        f"the diffuse objects need {need / 2**20:.0f} MiB of GPU memory ({listed}), over the "
        f"{budget_mb:.0f} MiB budget. Lower the point density or raise the budget in the add-on preferences."
    )
