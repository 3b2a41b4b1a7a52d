"""The add-on's version, read from blender_manifest.toml so it has one source."""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

MANIFEST = Path(__file__).resolve().parent.parent / "blender_manifest.toml"


@cache
def manifest() -> dict:
    """The parsed manifest (the zip and the editable install both keep it at the package root)."""
    with MANIFEST.open("rb") as fh:
        return tomllib.load(fh)


def version() -> str:
    """The add-on version string, e.g. ``"0.1.0"``."""
    return str(manifest()["version"])
