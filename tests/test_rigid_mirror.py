"""A reflector's rigid move keeps what only its shape decides: its shape key stays through rotations and
translations of its object (not through a change of its scale), and the renderer keeps the mirrors'
hierarchy and horizon bounds through the move, mapping the frame's coordinates to the hierarchy's.
The moved frame is the frame a fresh renderer draws."""

from dataclasses import replace

import bpy
import numpy as np
import pytest
import scenes_numpy as S
from blend_helpers import make_mesh
from mathutils import Euler, Vector

from c3rc_reflections.addon.blender import scene_data
from c3rc_reflections.addon.blender.scene_cache import reflector_of
from c3rc_reflections.addon.dev import shapes


def _reflector(obj):
    return reflector_of(scene_data.read_mesh(obj, bpy.context.evaluated_depsgraph_get()))


def test_the_shape_key_stays_through_rigid_moves_only(blank_file):
    v, f = shapes.torus(segments=24, sides=12)
    obj = make_mesh("Torus", v, f)
    obj.scale = (1.0, 2.0, 1.0)
    bpy.context.view_layer.update()
    before = _reflector(obj)
    obj.location = Vector((3.0, -1.0, 0.5))
    obj.rotation_euler = Euler((0.3, -0.7, 1.9))
    bpy.context.view_layer.update()
    moved = _reflector(obj)
    assert moved.key != before.key  # its world vertices changed
    assert moved.shape_key == before.shape_key
    assert np.allclose(moved.pose, np.array(obj.matrix_world), atol=1e-12)
    # what the pose promises: the vertices are the first ones moved by pose_b @ inv(pose_a)
    t = moved.pose @ np.linalg.inv(before.pose)
    assert np.allclose(before.vertices @ t[:3, :3].T + t[:3, 3], moved.vertices, atol=1e-9)
    assert np.allclose(t[:3, :3].T @ t[:3, :3], np.eye(3), atol=1e-6)  # a rotation (float32 matrices)
    obj.scale = (1.0, 2.5, 1.0)  # not a rigid move: a new shape
    bpy.context.view_layer.update()
    assert _reflector(obj).shape_key != before.shape_key


def _placed(reflector, pose, key):
    v, n = reflector.vertices, reflector.normals
    return replace(
        reflector,
        vertices=v @ pose[:3, :3].T + pose[:3, 3],
        normals=n @ pose[:3, :3].T,
        key=key,
        shape_key="torus",
        pose=pose,
    )


def _at_rest_and_moved():
    """The torus beside a box, and its torus (shape keyed) at rest and turned and shifted."""
    inp = S.torus_beside_a_box()
    base = inp.reflectors[0]
    return inp, _placed(base, np.eye(4), "at rest"), _placed(base, S.turned(0.4, (0.15, -0.1, 0.05)), "moved")


def _with_own_depth(inp, box, reflectors):
    """inp showing ``reflectors``, each hiding what is behind it by its own depth (which follows its
    moves: frame.reflector_occluder), and the ``box`` occluders."""
    from c3rc_reflections.addon.core.frame import reflector_occluder

    inp.reflectors, inp.occluders = list(reflectors), [*map(reflector_occluder, reflectors), *box]


def _assert_draws_alike(x, y):
    """Two frames of one view: float32 rounds moved triangles differently, so a few edge pixels may
    differ, not the picture, and the position AOV's mask (drawn over the reflectors' depth) agrees."""
    differ = np.abs(x["image"] - y["image"]).max(axis=-1) > 2e-3
    assert differ.mean() < 0.002, differ.mean()
    a, b = (np.isfinite(f["position"][..., 0]) for f in (x, y))
    assert b.sum() > 200 and (a != b).mean() < 0.002


@pytest.mark.gpu
def test_a_rigid_move_keeps_the_hierarchy_and_draws_as_a_fresh_renderer(gpu_info):
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 has no compute path (pass 1c runs there only)")
    inp, at_rest, turned = _at_rest_and_moved()
    kept = ReflectionRenderer(forward_path="compute")
    fresh = ReflectionRenderer(forward_path="compute")
    try:
        inp.reflectors = [at_rest]
        for _ in range(2):  # the bounds are made on the second frame of a shape
            kept.render(inp)
        hierarchy = kept._mirror_mesh[1]
        inp.reflectors = [turned]
        moved = kept.render(inp)
        assert kept._mirror_mesh[1] is hierarchy  # kept through the move, not built again
        assert moved["stats"].second_hits_skipped > 1000  # and its bounds with it
        # A renderer that never saw it at rest: the hierarchy built where it now is.
        inp.reflectors = [replace(inp.reflectors[0], shape_key=None, pose=None)]
        for _ in range(2):
            again = fresh.render(inp)
    finally:
        kept.free()
        fresh.free()
    a, b = moved["stats"], again["stats"]
    assert b.second_hits > 100
    assert abs(a.second_hits - b.second_hits) <= 0.01 * b.second_hits
    assert abs(a.second_hits_skipped - b.second_hits_skipped) <= 0.01 * b.second_hits_skipped
    # float32 rounds the moved rays differently: a few edge pixels may differ, not the picture
    differ = np.abs(moved["image"] - again["image"]).max(axis=-1) > 2e-3
    assert differ.mean() < 0.002, differ.mean()


@pytest.mark.gpu
def test_a_rigid_move_uploads_no_mesh_and_draws_as_a_fresh_renderer(gpu_info):
    """The moved torus keeps its GPU meshes (the composite's, its depth's and, on the compute path,
    its surface for the second hits): the move uploads matrices. Its image and position AOV are a
    fresh renderer's, which builds them where it now is."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    inp, at_rest, turned = _at_rest_and_moved()
    box = inp.occluders[1:]
    kept, fresh = ReflectionRenderer(), ReflectionRenderer()
    try:
        _with_own_depth(inp, box, [at_rest])
        for _ in range(2):  # the horizon bounds are made on the second frame of a shape
            kept.render(inp)
        builds = kept.batch_builds
        _with_own_depth(inp, box, [turned])
        moved = kept.render(inp, aov=True)
        assert kept.batch_builds == builds, "a rigid move uploaded a mesh"
        _with_own_depth(inp, box, [replace(turned, shape_key=None, pose=None)])
        for _ in range(2):
            again = fresh.render(inp, aov=True)
        assert fresh.batch_builds >= 2  # the counter counts: the composite's and the depth's at least
    finally:
        kept.free()
        fresh.free()
    _assert_draws_alike(moved, again)


@pytest.mark.gpu
def test_copies_of_one_shape_share_their_meshes_and_draw_as_two_shapes_do(gpu_info):
    """Two tori of one shape (linked duplicates), each seeing the other: one composite and one depth
    mesh on the GPU for both, each copy's own second-hit surface (their horizon bounds differ), and a
    frame builds nothing once they are there; the image is that of two unrelated tori."""
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    inp, first, _ = _at_rest_and_moved()
    second = replace(_placed(first, S.turned(0.8, (-2.4, 0.9, 0.0)), "second"), name="R copy")
    box = inp.occluders[1:]
    copies, unrelated = ReflectionRenderer(), ReflectionRenderer()
    try:
        _with_own_depth(inp, box, [first, second])
        for _ in range(2):  # the horizon bounds are made on the second frame
            copies.render(inp)
        builds = copies.batch_builds
        copies.forget_plan()
        one = copies.render(inp, aov=True)
        assert copies.batch_builds == builds, "a frame of the two copies built a mesh"
        _with_own_depth(inp, box, [replace(r, shape_key=None, pose=None) for r in (first, second)])
        for _ in range(2):
            two = unrelated.render(inp, aov=True)
        assert len(copies._batches) < len(unrelated._batches)  # one GPU copy of the meshes they share
    finally:
        copies.free()
        unrelated.free()
    _assert_draws_alike(one, two)


@pytest.mark.gpu
def test_a_rigid_move_keeps_the_mirrors_own_points(gpu_info, monkeypatch):
    """The vertex path draws the mirror's own points: a turned and shifted torus keeps them (sampled
    once, on the GPU once, moved by the source's matrix) and draws as a fresh renderer does."""
    from c3rc_reflections.addon.core import mirror_points
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    sampled = []
    original = mirror_points.mirror_source
    monkeypatch.setattr(
        mirror_points, "mirror_source", lambda *a, **k: sampled.append(1) or original(*a, **k)
    )
    monkeypatch.setattr(mirror_points, "_cache", type(mirror_points._cache)())
    inp, at_rest, turned = _at_rest_and_moved()
    kept = ReflectionRenderer(forward_path="vertex")
    fresh = ReflectionRenderer(forward_path="vertex")
    try:
        inp.reflectors = [at_rest]
        kept.render(inp)
        uploads = kept.uploads
        inp.reflectors = [turned]
        moved = kept.render(inp, aov=True)
        assert len(sampled) == 1 and kept.uploads == uploads  # not sampled, not uploaded again
        assert moved["stats"].mirror_points > 0
        # A renderer (and a cache) that never saw it at rest: its points sampled where it now is.
        monkeypatch.setattr(mirror_points, "_cache", type(mirror_points._cache)())
        inp.reflectors = [replace(inp.reflectors[0], shape_key=None, pose=None)]
        again = fresh.render(inp, aov=True)
        assert len(sampled) == 2
    finally:
        kept.free()
        fresh.free()
    # the same samples (one seed, the same triangles and areas), moved: the same picture
    differ = np.abs(moved["image"] - again["image"]).max(axis=-1) > 2e-3
    assert differ.mean() < 0.002, differ.mean()
    assert (
        abs(moved["stats"].mirror_points - again["stats"].mirror_points)
        <= 0.01 * again["stats"].mirror_points
    )
    # where the torus shows its own points: the same pixels
    a, b = moved["self_reflection"], again["self_reflection"]
    assert b.sum() > 100 and (a & b).sum() >= 0.99 * max(a.sum(), b.sum())
