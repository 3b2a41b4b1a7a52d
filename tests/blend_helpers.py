"""Building test scenes with bpy: one way to add a mesh object (with a Principled material if asked)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def make_mesh(name, verts, faces, location=(0, 0, 0), color=None, metallic=None, roughness=None):
    """A mesh object linked to the scene; ``color``/``metallic``/``roughness`` give it a material."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(verts).tolist(), [], np.asarray(faces).tolist())
    if color is not None or metallic is not None or roughness is not None:
        mesh.materials.append(material(name, color, metallic or 0.0, 0.6 if roughness is None else roughness))
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    bpy.context.scene.collection.objects.link(obj)
    return obj


def material(name, color, metallic, roughness):
    """A material whose Principled BSDF (and viewport values) carry these settings."""
    mat = bpy.data.materials.new(name)
    mat.metallic, mat.roughness = metallic, roughness
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    bsdf = mat.node_tree.nodes.get("Principled BSDF") if mat.node_tree is not None else None
    if bsdf is not None:
        if color is not None:
            bsdf.inputs["Base Color"].default_value = (*color, 1.0)
        bsdf.inputs["Metallic"].default_value = metallic
        bsdf.inputs["Roughness"].default_value = roughness
    if color is not None:
        mat.diffuse_color = (*color, 1.0)
    return mat


def build_example(name: str, out_dir: Path) -> Path:
    """examples/scenes.py's ``name`` written to ``out_dir`` (in a fresh Blender process, as `make demo`
    builds them); its .blend path."""
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "scenes.py"), "--out", str(out_dir), name],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return Path(out_dir) / f"{name}.blend"
