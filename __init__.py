"""C3RC Reflections: accurate mirror reflections on curved reflectors, live in the 3D viewport.

Only ``register``/``unregister`` live here, and nothing imports bpy at module level: pytest imports
this file while collecting, and the numeric core must stay importable without Blender.
"""

from __future__ import annotations


def register() -> None:
    """Register the add-on's classes, properties, handlers and command line sub-command."""
    from . import operators
    from .addon import registry

    registry.register(operators.CLASSES)


def unregister() -> None:
    """Undo everything ``register`` did; safe to call after a partial registration."""
    from .addon import registry

    registry.unregister()
