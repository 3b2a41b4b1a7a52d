"""Run in a fresh interpreter: install the zip into a throw-away user folder, enable, check, remove.

Usage: python tests/_install_zip.py ZIP  -> prints one JSON line describing each stage.
BLENDER_USER_RESOURCES must point at an empty folder before bpy is imported (the caller sets it).
"""

import contextlib
import importlib
import io
import json
import sys

import bpy

MODULE = "bl_ext.user_default.c3rc_reflections"


def state() -> dict:
    import addon_utils

    return {
        "module_loaded": MODULE in sys.modules,
        "enabled": MODULE in {a.module for a in bpy.context.preferences.addons},
        "addon_utils_enabled": bool(addon_utils.check(MODULE)[1]),
        "operators": sorted(n for n in ("C3RC_OT_set_role", "C3RC_OT_doctor") if hasattr(bpy.types, n)),
        "scene_prop": hasattr(bpy.types.Scene, "c3rc"),
        "object_prop": hasattr(bpy.types.Object, "c3rc"),
        "load_handlers": sorted(
            f"{f.__module__}.{f.__name__}"
            for f in [*bpy.app.handlers.load_pre, *bpy.app.handlers.load_post]
            if "c3rc" in f.__module__
        ),
    }


zip_path = sys.argv[1]
result = {}
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
result["installed"] = state()
mod = sys.modules.get(MODULE)
result["installed"]["package_file"] = getattr(mod, "__file__", None)
# The developer tools are not in the zip: their sub-commands say so and where they run instead.
cli = importlib.import_module(MODULE + ".addon.cli.main")
err = io.StringIO()
with contextlib.redirect_stderr(err):
    result["installed"]["bench_exit"] = cli.run(["bench", "--quick"])
result["installed"]["bench_message"] = err.getvalue()
bpy.ops.preferences.addon_disable(module=MODULE)
result["disabled"] = state()
repo_index = [r.module for r in bpy.context.preferences.extensions.repos].index("user_default")
bpy.ops.extensions.package_uninstall(repo_index=repo_index, pkg_id="c3rc_reflections")
result["uninstalled"] = state()
print("C3RC_RESULT " + json.dumps(result))
