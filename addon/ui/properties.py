"""Settings stored in the .blend: one PropertyGroup on Scene, one on Object."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
)

from ..core.lod import DEFAULT_LOD_PX

ROLE_ITEMS = [
    ("AUTO", "Automatic", "Reflector if the material is metallic with low roughness, else a diffuse source"),
    ("REFLECTOR", "Reflector", "Show C3RC reflections of the diffuse sources on this mesh"),
    ("DIFFUSE", "Diffuse Source", "Sample this mesh into points that reflectors show"),
    ("IGNORE", "Ignore", "Neither reflect nor be reflected"),
]

BACKGROUND_ITEMS = [
    ("WORLD", "World", "Rays that miss every diffuse object show the world colour or environment texture"),
    ("COLOR", "Custom Colour", "Rays that miss every diffuse object show the colour chosen below"),
]


def _on_enabled(self: C3RC_PG_scene, context: bpy.types.Context) -> None:
    from . import preferences, viewport

    if self.enabled and not self.initialized:
        # The first time a scene turns reflections on it takes the density from the preferences.
        self.initialized = True
        default = preferences.current(context).default_density
        if default > 0.0 and self.density == 0.0:
            self.density = default
    if not self.enabled:
        viewport.release_gpu()  # an overlay that is off holds no GPU memory
    viewport.tag_redraw()


def _redraw(_self: bpy.types.PropertyGroup, _context: bpy.types.Context) -> None:
    from . import viewport

    viewport.tag_redraw()


def _debug_rays_changed(self: bpy.types.PropertyGroup, context: bpy.types.Context) -> None:
    _redraw(self, context)
    # Follow the mouse so the hovered triangle's rays show too; needs a real window's event loop.
    if self.debug_rays and not bpy.app.background and context.window is not None:
        try:
            bpy.ops.c3rc.track_hover("INVOKE_DEFAULT")
        except RuntimeError:
            pass  # no 3D view to track here: the selected reflectors still show their rays


class C3RC_PG_scene(bpy.types.PropertyGroup):
    """Scene-wide C3RC settings."""

    enabled: BoolProperty(
        name="Reflections",
        description="Draw C3RC reflections on the reflectors in the 3D viewport",
        default=False,
        update=_on_enabled,
    )
    initialized: BoolProperty(
        name="Initialised",
        description="Reflections were turned on once in this scene (the preferences' density was applied)",
        default=False,
        options={"HIDDEN"},
    )
    density: FloatProperty(
        name="Point Density",
        description=(
            "Points sampled per square unit of diffuse surface (0 = automatic: chosen from the splat size "
            "and the view). Higher is sharper, slower and uses more GPU memory"
        ),
        default=0.0,
        min=0.0,
        soft_max=1e6,
        update=_redraw,
    )
    leaf_size: IntProperty(
        name="Leaf Size",
        description="Most points in one kd-tree leaf: smaller leaves cull tighter but cost more traversal",
        default=64,
        min=1,
        soft_max=1024,
        update=_redraw,
    )
    splat_size: FloatProperty(
        name="Splat Size",
        description="Size of a reflected point on screen, in pixels",
        default=2.0,
        min=1.0,
        max=16.0,
        subtype="PIXEL",
        update=_redraw,
    )
    multiple_projections: BoolProperty(
        name="Multiple Projections",
        description="Render every valid projection of a point, not only the first",
        default=True,
        update=_redraw,
    )
    shadows: BoolProperty(
        name="Shadows",
        description=(
            "Every lamp with Shadow on casts the scene's shadows on what the mirror shows (depth maps; the "
            "strongest lamps while the atlas' 13 tiles last)"
        ),
        default=True,
        update=_redraw,
    )
    self_reflection: BoolProperty(
        name="Self-Reflection",
        description=(
            "Show the mirror where it reflects itself (a spout on its body, a dish's far side): the "
            "reflectors are sampled into points too. Left out where a lone reflector is convex"
        ),
        default=True,
        update=_redraw,
    )
    level_of_detail: BoolProperty(
        name="Level of Detail",
        description=(
            "Draw a group of points as one splat where the mirror shrinks it below a pixel: the cost "
            "follows the reflection's pixels, not the point count"
        ),
        default=True,
        update=_redraw,
    )
    lod_pixels: FloatProperty(
        name="LOD Error",
        description="Largest error, in pixels, a group's splat may have against its points",
        default=DEFAULT_LOD_PX,
        min=0.1,
        max=8.0,
        subtype="PIXEL",
        update=_redraw,
    )
    background: EnumProperty(
        name="Background",
        description="What reflected rays that hit no diffuse object show",
        items=BACKGROUND_ITEMS,
        default="WORLD",
        update=_redraw,
    )
    background_color: FloatVectorProperty(
        name="Background Colour",
        description="Colour shown by reflected rays that hit no diffuse object (when Background is Custom)",
        subtype="COLOR",
        size=3,
        min=0.0,
        soft_max=1.0,
        default=(0.05, 0.05, 0.05),
        update=_redraw,
    )
    debug_rays: BoolProperty(
        name="Construction Rays",
        description=(
            "Draw the C3RC of each triangle of the selected reflectors, and of the reflector triangle "
            "under the mouse: the triangle in grey and its three construction rays (the eye ray "
            "reflected at the vertex normals) in red, as in the paper's figure 3"
        ),
        default=False,
        update=_debug_rays_changed,
    )
    debug_ray_length: FloatProperty(
        name="Ray Length",
        description="Length of the drawn construction rays",
        default=0.5,
        min=0.0,
        soft_max=10.0,
        subtype="DISTANCE",
        unit="LENGTH",
        update=_redraw,
    )
    debug_leaves: BoolProperty(
        name="Leaf Boxes",
        description="Draw the bounding boxes of the kd-tree leaves of every diffuse source",
        default=False,
        update=_redraw,
    )
    debug_heatmap: BoolProperty(
        name="Candidate Heat Map",
        description=(
            "Colour each reflector triangle by how many candidate points its camera projects "
            "(blue few, red many; grey none)"
        ),
        default=False,
        update=_redraw,
    )


class C3RC_PG_object(bpy.types.PropertyGroup):
    """Per-object C3RC role."""

    role: EnumProperty(
        name="C3RC Role",
        description="What this object does for C3RC reflections",
        items=ROLE_ITEMS,
        update=_redraw,
    )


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


@contextmanager
def registered() -> Iterator[None]:
    """Scene and object settings readable for a console command (``c3rc render``, ``c3rc compare``).

    The values saved in a .blend (roles, density, ...) are ID properties: they come back as soon as these
    classes are registered, so the command reads what the viewport would. When the add-on itself is
    registered (``blender -b --command c3rc``) nothing is done.
    """
    if hasattr(bpy.types.Scene, "c3rc") and hasattr(bpy.types.Object, "c3rc"):
        yield
        return
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    attach()
    try:
        yield
    finally:
        detach()
        for cls in reversed(CLASSES):
            bpy.utils.unregister_class(cls)
