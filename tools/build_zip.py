"""Build and validate the extension zip with Blender's own tool (``blender_ext.py`` from the bpy wheel).

No Blender binary is needed: ``blender_ext.py`` is stdlib-only and ships inside every bpy wheel.
Usage: python tools/build_zip.py [--out DIR]  ->  prints the path of DIR/c3rc_reflections-<version>.zip
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def find_blender_ext() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("error: bpy is not installed in this Python; run `make zip` (it creates the venv first)")
    pkg = Path(next(iter(spec.submodule_search_locations)))
    found = sorted(pkg.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    if not found:
        sys.exit(f"error: blender_ext.py not found under {pkg}; is this a complete bpy wheel?")
    return found[-1]


def build_zip(out_dir: Path) -> Path:
    """Build the zip into ``out_dir`` and validate it; raises CalledProcessError on failure."""
    tool = find_blender_ext()
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    target = out_dir / f"{manifest['id']}-{manifest['version']}.zip"
    target.unlink(missing_ok=True)
    run = [sys.executable, str(tool)]
    subprocess.run([*run, "build", "--source-dir", str(ROOT), "--output-filepath", str(target)], check=True)
    subprocess.run([*run, "validate", str(target)], check=True)
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "dist", help="output folder (default: dist)")
    args = parser.parse_args()
    try:
        print(build_zip(args.out.resolve()))
    except subprocess.CalledProcessError as exc:
        sys.exit(f"error: {' '.join(exc.cmd[1:3])} failed with status {exc.returncode}")


if __name__ == "__main__":
    main()
