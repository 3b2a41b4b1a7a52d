"""Settings stored in the .blend: one PropertyGroup on Scene, one on Object."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

ROLE_ITEMS = [
    ("AUTO", "Automatic", "Reflector if the material is metallic with low roughness, else a diffuse source"),
    ("REFLECTOR", "Reflector", "Show C3RC reflections of the diffuse sources on this mesh"),
    ("DIFFUSE", "Diffuse Source", "Sample this mesh into points that reflectors show"),
    ("IGNORE", "Ignore", "Neither reflect nor be reflected"),
]


class C3RC_PG_scene(bpy.types.PropertyGroup):
    """Scene-wide C3RC settings."""

    enabled: BoolProperty(
        name="Reflections", description="Draw C3RC reflections in the viewport", default=False
    )
    density: FloatProperty(
        name="Point Density",
        description="Points sampled per square unit of diffuse surface (0 = chosen from the splat size)",
        default=0.0,
        min=0.0,
        soft_max=1e6,
    )
    leaf_size: IntProperty(
        name="Leaf Size",
        description="Most points in one kd-tree leaf: smaller leaves cull tighter but cost more traversal",
        default=64,
        min=1,
        soft_max=1024,
    )
    splat_size: FloatProperty(
        name="Splat Size",
        description="Size of a reflected point on screen",
        default=2.0,
        min=1.0,
        max=16.0,
        subtype="PIXEL",
    )
    multiple_projections: BoolProperty(
        name="Multiple Projections",
        description="Render every valid projection of a point, not only the first",
        default=True,
    )


class C3RC_PG_object(bpy.types.PropertyGroup):
    """Per-object C3RC role."""

    role: EnumProperty(name="C3RC Role", description="What this object does for C3RC", items=ROLE_ITEMS)


CLASSES = [C3RC_PG_scene, C3RC_PG_object]

# (owner type, attribute name, property group) attached after the classes are registered.
POINTERS = [(bpy.types.Scene, "c3rc", C3RC_PG_scene), (bpy.types.Object, "c3rc", C3RC_PG_object)]


def attach() -> None:
    """Attach the PropertyGroups to Scene and Object."""
    for owner, attr, group in POINTERS:
        setattr(owner, attr, PointerProperty(type=group))


def detach() -> None:
    """Remove the attached properties (values stay in saved .blend files and come back on register)."""
    for owner, attr, _group in POINTERS:
        if hasattr(owner, attr):
            delattr(owner, attr)
