"""Procedural example scenes (no external files): each builds a fresh .blend with bpy.

Run ``python examples/scenes.py --out out/examples`` (in a venv made by ``make``) to write them all;
``make demo`` does that and renders them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

from c3rc_reflections.addon.dev import shapes
from c3rc_reflections.addon.ui import properties


def _reset() -> None:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = 384
    scene.render.resolution_percentage = 100
    world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True  # always on (and deprecated) from 5.0
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.35, 0.45, 0.6, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    world.color = (0.35, 0.45, 0.6)
    scene.world = world
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), 0.0, math.radians(30))
    scene.collection.objects.link(sun)


def _material(name: str, color: tuple, metallic: float = 0.0, roughness: float = 0.6) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    mat.diffuse_color = (*color, 1.0)
    mat.metallic = metallic
    mat.roughness = roughness
    return mat


def _mesh(
    name: str,
    verts: np.ndarray,
    faces: np.ndarray,
    mat: bpy.types.Material,
    smooth: bool,
    loc: tuple = (0, 0, 0),
):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts.tolist(), [], faces.tolist())
    mesh.validate()
    mesh.materials.append(mat)
    mesh.polygons.foreach_set("use_smooth", [smooth] * len(mesh.polygons))
    obj = bpy.data.objects.new(name, mesh)
    obj.location = loc
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _facing(location: tuple, target: tuple) -> object:
    """The rotation that points a camera's or a lamp's -Z from ``location`` at ``target``, Y up."""
    return (Vector(target) - Vector(location)).to_track_quat("-Z", "Y").to_euler()


def _camera(location: tuple, target: tuple, lens: float = 50.0) -> None:
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.lens = lens
    cam.location = location
    cam.rotation_euler = _facing(location, target)
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam


MIRROR = None  # a Part's colour for the mirror material


@dataclass(frozen=True)
class Part:
    """One mesh object of an example: its mesh, colour (MIRROR: the mirror material), shading, place."""

    name: str
    mesh: tuple[np.ndarray, np.ndarray]
    color: tuple[float, float, float] | None
    smooth: bool = True
    loc: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _mirror() -> bpy.types.Material:
    return _material("Mirror", (0.95, 0.95, 0.95), metallic=1.0, roughness=0.02)


def _build_parts(parts: list[Part], camera: tuple[tuple, tuple]) -> None:
    _reset()
    for part in parts:
        mat = _mirror() if part.color is MIRROR else _material(part.name, part.color)
        _mesh(part.name, *part.mesh, mat, smooth=part.smooth, loc=part.loc)
    _camera(*camera)


def teapot_like() -> None:
    """A teapot-like reflector (round body, handle, spout, knob) with a box beside it."""
    _build_parts(
        [
            Part("Teapot", shapes.teapot_like(), MIRROR),
            Part("Box", shapes.box((0.7, 0.7, 0.7)), (0.8, 0.1, 0.05), smooth=False, loc=(1.5, -1.3, -0.1)),
            Part("Ring", shapes.torus(0.35, 0.12), (0.1, 0.6, 0.15), loc=(-1.0, -1.4, 0.3)),
        ],
        camera=((2.5, -5.5, 2.0), (0.0, 0.0, 0.0)),
    )


def concave_bowl() -> None:
    """A concave spherical mirror with a small object near its centre of curvature."""
    bowl = shapes.bowl(radius=2.0, segments=64, rings=24, opening_deg=60.0)
    cube = Part("Cube", shapes.box((0.3, 0.3, 0.3)), (0.9, 0.4, 0.05), smooth=False, loc=(0.25, 0.0, 1.7))
    _build_parts([Part("Bowl", bowl, MIRROR), cube], camera=((0.0, -3.0, 4.5), (0.0, 0.0, 0.6)))


def planar_mirror() -> None:
    """A flat square mirror with a box standing on it."""
    box = Part("Box", shapes.box((0.8, 0.8, 0.8)), (0.1, 0.2, 0.85), smooth=False, loc=(0.0, 0.0, 0.8))
    mirror = Part("Mirror", shapes.plane(4.0, 4), MIRROR, smooth=False)
    _build_parts([mirror, box], camera=((0.0, -5.0, 2.5), (0.0, 0.0, 0.3)))


def intersecting_sphere() -> None:
    """An object pushed into a sphere mirror (the paper's figure 2): correct up to the contact."""
    tv, tf = shapes.torus(0.5, 0.15, 64, 16)
    ring = Part("Ring", (tv[:, [0, 2, 1]], tf), (0.9, 0.75, 0.1), loc=(0.9, -0.5, 0.0))
    sphere = Part("Sphere", shapes.uv_sphere(1.0, 96, 48), MIRROR)
    _build_parts([sphere, ring], camera=((0.0, -4.5, 1.2), (0.0, 0.0, 0.0)))


def sphere_over_floor() -> None:
    """A sphere mirror standing on a large floor, a cube near it and a column far out: the mirror
    minifies the floor towards its rim, where reflected points come from far away."""
    floor = Part(
        "Floor", shapes.box((30.0, 30.0, 0.2)), (0.55, 0.5, 0.45), smooth=False, loc=(0.0, 0.0, -0.1)
    )
    cube = Part("Cube", shapes.box((0.6, 0.6, 0.6)), (0.8, 0.15, 0.1), smooth=False, loc=(1.6, -1.0, 0.3))
    column = Part("Column", shapes.box((0.8, 0.8, 3.0)), (0.1, 0.3, 0.8), smooth=False, loc=(-6.0, 5.0, 1.5))
    sphere = Part("Sphere", shapes.uv_sphere(1.0, 96, 48, center=(0.0, 0.0, 1.0)), MIRROR)
    _build_parts([sphere, floor, cube, column], camera=((0.0, -5.0, 2.2), (0.0, 0.0, 0.9)))


def concave_dish() -> None:
    """A shallow concave mirror with a small object at its focus (half the radius of curvature above
    its bottom): the mirror magnifies it over most of its area, and points show more than once."""
    dish = Part("Dish", shapes.bowl(radius=3.0, segments=96, rings=32, opening_deg=40.0), MIRROR)
    cube = Part("Cube", shapes.box((0.25, 0.25, 0.25)), (0.9, 0.5, 0.05), smooth=False, loc=(0.0, 0.0, 1.5))
    _build_parts(
        [dish, cube], camera=((0.0, -1.0, 12.0), (0.0, 0.0, 0.3), 110.0)
    )  # far: rays meet near the focus


def _lamp(
    name: str,
    kind: str,
    loc: tuple,
    energy: float,
    radius: float = 0.1,
    color: tuple = (1.0, 1.0, 1.0),
    aim: tuple | None = None,
    **settings: float,
) -> None:
    """A lamp at ``loc`` (pointed at ``aim``), with further light ``settings`` (a spot's size, blend)."""
    lamp = bpy.data.objects.new(name, bpy.data.lights.new(name, kind))
    lamp.data.energy, lamp.data.color, lamp.location = energy, color, loc
    lamp.data.shadow_soft_size = radius
    for key, value in settings.items():
        setattr(lamp.data, key, value)
    if aim is not None:
        lamp.rotation_euler = _facing(loc, aim)
    bpy.context.scene.collection.objects.link(lamp)


def _figure() -> tuple[np.ndarray, np.ndarray]:
    """A figure-sized mesh (about 1.7 units tall): body, head and two arms, one object."""
    parts = [
        shapes.box((0.45, 0.3, 0.8), center=(0.0, 0.0, 1.0)),  # body
        shapes.uv_sphere(0.17, 24, 12, center=(0.0, 0.0, 1.58)),  # head
        shapes.box((0.12, 0.12, 0.7), center=(-0.32, 0.0, 1.05)),  # arms
        shapes.box((0.12, 0.12, 0.7), center=(0.32, 0.0, 1.05)),
        shapes.box((0.16, 0.18, 0.62), center=(-0.12, 0.0, 0.31)),  # legs
        shapes.box((0.16, 0.18, 0.62), center=(0.12, 0.0, 0.31)),
    ]
    verts, faces, base = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def sphere_and_figure() -> None:
    """A sphere mirror beside a figure under a sun and a warm point lamp, on a floor."""
    floor = Part("Floor", shapes.box((12.0, 12.0, 0.2)), (0.5, 0.5, 0.5), smooth=False, loc=(0.0, 0.0, -0.1))
    figure = Part("Figure", _figure(), (0.75, 0.6, 0.45), smooth=False, loc=(1.5, -0.9, 0.0))
    sphere = Part("Sphere", shapes.uv_sphere(0.8, 96, 48, center=(0.0, 0.0, 0.8)), MIRROR)
    _build_parts([sphere, figure, floor], camera=((0.6, -5.5, 1.6), (0.4, 0.0, 0.8)))
    _lamp("Lamp", "POINT", (2.5, -2.5, 2.2), 400.0, radius=0.15, color=(1.0, 0.8, 0.6))


def chrome_torus() -> None:
    """A chrome torus standing up, a rod through its hole and a cube beside it, under a sun and a lamp."""
    tv, tf = shapes.torus(1.0, 0.35, 96, 32)
    torus = Part("Torus", (tv[:, [0, 2, 1]], tf), MIRROR, loc=(0.0, 0.0, 1.35))
    rod = Part("Rod", shapes.box((0.2, 2.4, 0.2)), (0.15, 0.35, 0.85), smooth=False, loc=(0.0, 0.0, 1.35))
    cube = Part("Cube", shapes.box((0.6, 0.6, 0.6)), (0.85, 0.2, 0.1), smooth=False, loc=(1.9, -0.8, 0.3))
    floor = Part("Floor", shapes.box((12.0, 12.0, 0.2)), (0.5, 0.5, 0.5), smooth=False, loc=(0.0, 0.0, -0.1))
    _build_parts([torus, rod, cube, floor], camera=((1.2, -6.0, 2.2), (0.0, 0.0, 1.2)))
    _lamp("Lamp", "POINT", (-2.0, -2.5, 3.0), 300.0, radius=0.2)


def glossy_sheet() -> None:
    """A wavy sheet of glossy plastic (a dielectric reflector, its role set: the AUTO role takes metals
    only) under a figure and a ball, a sun and a point lamp, the Filmic view transform: the sheet's own
    colour, lit and shadowed, under a few percent of reflection that grows towards grazing views."""
    v, f = shapes.plane(4.0, 64)
    v = v.copy()
    v[:, 2] = 0.25 * np.sin(2.2 * v[:, 0]) * np.cos(1.7 * v[:, 1])
    _build_parts(
        [
            Part("Sheet", (v, f), (0.05, 0.25, 0.12)),
            Part("Figure", _figure(), (0.8, 0.75, 0.3), smooth=False, loc=(0.4, 0.7, 0.1)),
            Part("Ball", shapes.uv_sphere(0.35, 32, 16), (0.2, 0.3, 0.9), loc=(-1.1, -0.3, 0.55)),
        ],
        camera=((0.0, -5.0, 2.6), (0.0, 0.2, 0.5)),
    )
    glaze = _material("Glaze", (0.05, 0.25, 0.12), metallic=0.0, roughness=0.0)
    glaze.node_tree.nodes["Principled BSDF"].inputs["IOR"].default_value = 1.5
    bpy.data.objects["Sheet"].data.materials[0] = glaze
    with properties.registered():  # the role is an ID property: it stays in the saved file
        bpy.data.objects["Sheet"].c3rc.role = "REFLECTOR"
    _lamp("Lamp", "POINT", (-1.5, -2.0, 2.5), 250.0, radius=0.1, color=(0.9, 0.9, 1.0))
    bpy.context.scene.view_settings.view_transform = "Filmic"


def brushed_sphere() -> None:
    """A brushed copper sphere (a metal of roughness 0.2: Cycles spreads each lamp's highlight into a
    glow) beside a figure on a floor, under a sun, a spot lamp and the AgX view transform."""
    floor = Part(
        "Floor", shapes.box((12.0, 12.0, 0.2)), (0.45, 0.5, 0.55), smooth=False, loc=(0.0, 0.0, -0.1)
    )
    figure = Part("Figure", _figure(), (0.3, 0.55, 0.75), smooth=False, loc=(-1.4, -0.8, 0.0))
    sphere = Part("Sphere", shapes.uv_sphere(0.8, 96, 48, center=(0.0, 0.0, 0.8)), MIRROR)
    _build_parts([sphere, figure, floor], camera=((-0.4, -5.5, 1.8), (-0.3, 0.0, 0.8)))
    copper = _material("Copper", (0.95, 0.64, 0.54), metallic=1.0, roughness=0.2)
    bpy.data.objects["Sphere"].data.materials[0] = copper
    _lamp("Spot", "SPOT", (2.2, -3.0, 3.2), 600.0, radius=0.05, aim=(0.0, 0.0, 0.6),
          spot_size=math.radians(55.0), spot_blend=0.25)  # fmt: skip
    bpy.context.scene.view_settings.view_transform = "AgX"


SCENES: dict[str, Callable[[], None]] = {
    "teapot_like": teapot_like,
    "concave_bowl": concave_bowl,
    "planar_mirror": planar_mirror,
    "intersecting_sphere": intersecting_sphere,
    "sphere_over_floor": sphere_over_floor,
    "concave_dish": concave_dish,
    "sphere_and_figure": sphere_and_figure,
    "chrome_torus": chrome_torus,
    "glossy_sheet": glossy_sheet,
    "brushed_sphere": brushed_sphere,
}


def build(name: str, out_dir: Path) -> Path:
    """Build scene ``name`` and save it as ``out_dir/name.blend``."""
    SCENES[name]()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/examples"))
    parser.add_argument(
        "names", nargs="*", default=list(SCENES), help=f"scenes (default: all of {list(SCENES)})"
    )
    args = parser.parse_args()
    for name in args.names:
        print(build(name, args.out))


if __name__ == "__main__":
    main()
