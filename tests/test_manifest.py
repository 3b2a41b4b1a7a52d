"""The manifest and the package layout that Blender and pytest rely on."""

import ast
import tomllib

from conftest import ROOT

GPL_COMPATIBLE = {"SPDX:GPL-2.0-or-later", "SPDX:GPL-3.0-or-later", "SPDX:GPL-3.0-only", "SPDX:GPL-2.0-only"}


def manifest() -> dict:
    return tomllib.loads((ROOT / "blender_manifest.toml").read_text())


def test_manifest_identity():
    m = manifest()
    assert m["id"] == "c3rc_reflections"
    assert m["name"] == "C3RC Reflections"
    assert m["type"] == "add-on"
    assert m["blender_version_min"] == "4.5.0"
    assert set(m["license"]) <= GPL_COMPATIBLE and m["license"]
    # The console command writes files outside Blender's own: declared, with a short reason (Blender's
    # validator: at most 64 characters, no trailing punctuation; `make zip` runs it).
    assert set(m["permissions"]) == {"files"}
    reason = m["permissions"]["files"]
    assert len(reason) <= 64 and reason[-1].isalnum()
    assert len(m["tagline"]) <= 64 and m["tagline"][-1].isalnum()


def test_version_has_one_source():
    from c3rc_reflections.addon.version import version

    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert version() == manifest()["version"] == pyproject["project"]["version"]


def test_root_init_does_not_import_bpy_at_top_level():
    tree = ast.parse((ROOT / "__init__.py").read_text())
    top_imports = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
    names = {a.name for n in top_imports for a in n.names} | {n.module for n in top_imports if n.module}
    assert not names & {"bpy", "gpu", "mathutils"}
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert functions == {"register", "unregister"}


def test_numeric_core_imports_without_bpy():
    """The core must stay importable where bpy is not: run it in a child with bpy blocked."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['bpy'] = None; sys.modules['gpu'] = None\n"
        "import importlib, pkgutil, c3rc_reflections.addon.core as core\n"
        "for m in pkgutil.iter_modules(core.__path__):\n"
        "    importlib.import_module(core.__name__ + '.' + m.name)\n"
        "print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
