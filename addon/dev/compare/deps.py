"""Lazy imports of the dev/test-only packages behind ``c3rc compare`` (the add-on itself needs none)."""

from __future__ import annotations

import importlib
from types import ModuleType

from ...cli.main import CLIError

# module -> the PyPI package that provides it (pinned in requirements/blender-*.txt)
PACKAGES = {
    "flip_evaluator": "flip-evaluator",
    "skimage": "scikit-image",
    "matplotlib": "matplotlib",
    "scipy": "scipy",
}


def require(module: str) -> ModuleType:
    """Import ``module`` or raise CLIError naming the package and how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        package = PACKAGES.get(module.split(".")[0], module)
        raise CLIError(
            f"c3rc compare needs the Python package '{package}' ({exc}); it is a dev/test dependency: "
            f"run `make venv` (installs requirements/blender-<version>.txt), or `pip install {package}` "
            "into the Python that runs Blender"
        ) from None


def check_all() -> None:
    """Fail early, before any rendering, when a metric or plotting package is missing."""
    for module in PACKAGES:
        require(module)
