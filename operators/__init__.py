"""Operators of C3RC Reflections (``bl_idname`` prefix ``c3rc.``)."""

from __future__ import annotations

from . import roles, system

CLASSES = [*roles.CLASSES, *system.CLASSES]
