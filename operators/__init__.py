"""Operators of C3RC Reflections (``bl_idname`` prefix ``c3rc.``)."""

from __future__ import annotations

from . import hover, resample, roles, system, view

CLASSES = [*roles.CLASSES, *view.CLASSES, *resample.CLASSES, *system.CLASSES, *hover.CLASSES]
