"""A tiny scene for ``c3rc compare`` tests: a sphere mirror with a box beside it (as in test_render)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def example_scenes():
    """examples/scenes.py as a module (it is a script folder, not a package)."""
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import scenes
    finally:
        sys.path.remove(str(ROOT / "examples"))
    return scenes


def sphere_and_box(out_dir: Path) -> Path:
    """Save ``out_dir/sphere_and_box.blend``: unit sphere mirror, a 0.5 box at (1.3, -0.6, 0.3)."""
    import bpy

    from c3rc_reflections.addon.dev import shapes

    s = example_scenes()
    sphere = s.Part("Sphere", shapes.uv_sphere(1.0, 48, 24), s.MIRROR)
    box = s.Part("Box", shapes.box((0.5, 0.5, 0.5)), (0.1, 0.8, 0.1), smooth=False, loc=(1.3, -0.6, 0.3))
    s._build_parts([sphere, box], camera=((0.0, -4.0, 0.8), (0.3, 0.0, 0.0)))
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "sphere_and_box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path
