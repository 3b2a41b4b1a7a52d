"""Registration of everything the add-on adds to Blender, and its exact undoing.

Classes come from one ``CLASSES`` list per module. The operators live outside ``addon`` (they use it,
it never imports them), so the extension root hands their classes in. What is registered is recorded
here, so that ``unregister`` removes exactly that, also after a registration that failed half-way.
"""

from __future__ import annotations

import atexit

import bpy
from bpy.app.handlers import persistent

from .blender import live, runtime
from .ui import preferences, properties

_registered_classes: list[type] = []
_cli_handle: object | None = None
_draw_handles: list[tuple[type, object]] = []


def all_classes(operator_classes: list[type]) -> list[type]:
    """Every class to register, in order: settings first, then operators, then the panels using them."""
    from .ui import panels

    return [*properties.CLASSES, *preferences.CLASSES, *operator_classes, *panels.CLASSES]


def add_draw_handler(space: type, callback: object, args: tuple, region: str, kind: str) -> object:
    """Add a draw handler that ``unregister`` and file loading will remove again."""
    handle = space.draw_handler_add(callback, args, region, kind)
    _draw_handles.append((space, handle))
    return handle


def remove_draw_handlers() -> None:
    while _draw_handles:
        space, handle = _draw_handles.pop()
        space.draw_handler_remove(handle, "WINDOW")


def add_viewport_handler() -> None:
    from .ui import viewport

    add_draw_handler(bpy.types.SpaceView3D, viewport.draw_callback, (), "WINDOW", "POST_VIEW")


@persistent
def _on_load_pre(*_args: object) -> None:
    # Draw handlers and GPU buffers outlive the file they were made for; drop them before another loads.
    remove_draw_handlers()
    _stop_timers()
    runtime.drop()


@persistent
def _on_load_post(*_args: object) -> None:
    if not _draw_handles:
        add_viewport_handler()


APP_HANDLERS = [
    (bpy.app.handlers.load_pre, _on_load_pre),
    (bpy.app.handlers.load_post, _on_load_post),
    *live.APP_HANDLERS,
]


def _at_exit() -> None:
    # bpy as a Python module (the wheel) frees its space types and command handlers after Python has
    # shut down; a Python draw handler or CLI command still registered then crashes the process on
    # exit (seen with bpy 4.5). Unregistering while Python still runs avoids that.
    try:
        unregister()
    except Exception:
        pass


def register(operator_classes: list[type]) -> None:
    """Register everything; a second call while registered does nothing (it must not roll back the first)."""
    global _cli_handle
    if _registered_classes:
        return
    if not bpy.app.binary_path:  # bpy imported as a module, not running inside the Blender executable
        atexit.unregister(_at_exit)
        atexit.register(_at_exit)
    try:
        for cls in all_classes(operator_classes):
            bpy.utils.register_class(cls)
            _registered_classes.append(cls)
        runtime.get()
        properties.attach()
        for handlers, fn in APP_HANDLERS:
            if fn not in handlers:
                handlers.append(fn)
        add_viewport_handler()
        if hasattr(bpy.utils, "register_cli_command") and _cli_handle is None:
            from .cli.main import CLI_ID, blender_command

            _cli_handle = bpy.utils.register_cli_command(CLI_ID, blender_command)
    except Exception:
        unregister()
        raise


def unregister() -> None:
    global _cli_handle
    from .. import gpu_shaders

    atexit.unregister(_at_exit)
    remove_draw_handlers()
    _stop_timers()
    runtime.drop()
    gpu_shaders.clear_cache()
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    for handlers, fn in APP_HANDLERS:
        while fn in handlers:
            handlers.remove(fn)
    properties.detach()
    while _registered_classes:
        bpy.utils.unregister_class(_registered_classes.pop())


def registered_state() -> dict[str, int]:
    """Counts of what is registered now (tests use it to prove unregister leaves nothing)."""
    return {
        "classes": len(_registered_classes),
        "draw_handlers": len(_draw_handles),
        "cli": int(_cli_handle is not None),
        "app_handlers": sum(fn in handlers for handlers, fn in APP_HANDLERS),
        "timers": sum(bpy.app.timers.is_registered(fn) for fn in _timer_functions()),
    }


def _timer_functions() -> list:
    from .ui import viewport

    return [*live.TIMERS, viewport._disable_overlay]


def _stop_timers() -> None:
    for fn in _timer_functions():
        if bpy.app.timers.is_registered(fn):
            bpy.app.timers.unregister(fn)
