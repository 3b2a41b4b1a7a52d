"""The mirror in its own reflection (core/mirror_points.py), checked on the GPU against exact rays."""

from dataclasses import replace

import numpy as np
import pytest
import raytrace
import scenes_numpy as S

from c3rc_reflections.addon.core.color import linear_to_srgb
from c3rc_reflections.addon.core.frame import FrameInputs, Occluder, Reflector
from c3rc_reflections.addon.core.views import look_at, perspective
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu

A_AT, A_R = np.array([0.0, 0.0, 0.0]), 1.0
B_AT, B_R = np.array([1.7, 0.5, 0.0]), 0.8
BOX = shapes.box((0.6, 0.6, 0.6))
BOX_AT = np.array([-1.6, 0.8, 0.2])
SKY = (0.2, 0.4, 0.9)
B_TINT = (1.0, 0.5, 0.2, 1.0)


def _sphere(center, radius):
    v, f = shapes.uv_sphere(radius, 96, 48)
    return v + center, f, v / radius


# Just behind B as A sees it: where B hides it, B's own points must win (no blending of the two).
BEHIND_B = np.array([2.75, 0.9, 0.0])


def _boxes(behind_b: bool) -> list[np.ndarray]:
    return [BOX_AT, BEHIND_B] if behind_b else [BOX_AT]


def two_spheres(size=(256, 192), behind_b=False, **kw) -> FrameInputs:
    """Sphere A beside sphere B (each sees the other) and a box (two: one just behind B), under a sky."""
    a, b = _sphere(A_AT, A_R), _sphere(B_AT, B_R)
    srcs = [
        S.source(f"box{i}", *BOX, (0.1, 0.8, 0.1), 40000, S.translation(*at))
        for i, at in enumerate(_boxes(behind_b))
    ]
    return FrameInputs(
        view_matrix=look_at((0.3, -4.5, 1.0), (0.3, 0.3, 0.1)),
        projection_matrix=perspective(np.radians(45.0), size[0] / size[1], 0.05, 100.0),
        viewport=size,
        reflectors=[Reflector("A", *a), Reflector("B", *b, tint=B_TINT)],
        sources=srcs,
        occluders=[Occluder(a[0], a[1]), Occluder(b[0], b[1])]
        + [Occluder(BOX[0] + at, BOX[1]) for at in _boxes(behind_b)],
        background=SKY,
        hole_radius=0,
        **kw,
    )


def exact_kinds(inp: FrameInputs) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel: (a reflector is seen, what its reflected ray meets: 0 sky, 1 the box, 2 a sphere)."""
    lo, hi = BOX_AT - 0.3, BOX_AT + 0.3  # the box is 0.6 wide
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    ta, tb = raytrace.hit_sphere(o, d, A_AT, A_R), raytrace.hit_sphere(o, d, B_AT, B_R)
    t_box = raytrace.hit_box(o, d, lo, hi)
    t = np.minimum(ta, tb)
    seen = np.isfinite(t) & (t < t_box)
    centre = np.where((ta <= tb)[..., None], A_AT, B_AT)
    other, other_r = np.where((ta <= tb)[..., None], B_AT, A_AT), np.where(ta <= tb, B_R, A_R)
    x = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    n = (x - centre) / np.linalg.norm(x - centre, axis=-1, keepdims=True)
    r = d - 2 * np.sum(d * n, -1, keepdims=True) * n
    x2 = x + 1e-6 * r
    oc = x2 - other
    b = np.sum(oc * r, -1)
    c = np.sum(oc * oc, -1) - other_r**2
    near = -b - np.sqrt(np.maximum(b * b - c, 0))
    t_other = np.where((b * b - c >= 0) & (near > 0), near, np.inf)
    t_box2 = raytrace.hit_box(x2, r, lo, hi)
    kind = np.where(t_other < t_box2, 2, np.where(np.isfinite(t_box2), 1, 0))
    return seen, np.where(seen, kind, -1)


@pytest.fixture
def renderer(gpu_info):
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    r = ReflectionRenderer(forward_path="vertex")
    yield r
    r.free()


# Splats dilate by about a pixel on the vertex path (fixed 2-px squares), not on the compute path.
SPURIOUS_BAR = {"compute": 0.1, "vertex": 0.5}
RECALL_BAR = {"compute": 0.99, "vertex": 0.92}


def test_each_mirror_shows_the_other_where_exact_rays_meet_it(path_renderer):
    path = path_renderer.forward_path
    inp = two_spheres()
    out = path_renderer.render(inp, aov=True)
    seen, kind = exact_kinds(inp)
    expected = seen & (kind == 2)
    mirror = out["self_reflection"]
    assert expected.sum() > 600
    # The vertex path draws the mirrors' own points; the compute path traces their second hits.
    drawn = (out["stats"].mirror_points > 0, out["stats"].second_hits > 0)
    assert drawn == ((False, True) if path == "compute" else (True, False)), drawn
    assert out["stats"].self_reflection_px == int(mirror.sum())
    recall = (mirror & expected).sum() / expected.sum()
    spurious = (mirror & ~expected).sum() / expected.sum()
    # Points alone: 0.94-0.96 at 30k points a mirror (0.96-1.0 at 200k); the compute path's traced
    # second hits: 0.996.
    assert recall >= RECALL_BAR[path], recall
    assert spurious <= SPURIOUS_BAR[path], spurious
    # What it shows is the other mirror's reflection of the sky, tinted by B (A is white): the second
    # bounce's colour, not a diffuse point's and not the environment of the first bounce.
    want = linear_to_srgb(np.asarray(SKY) * np.asarray(B_TINT[:3]))
    got = np.median(out["image"][mirror & expected][:, :3], axis=0)
    assert np.abs(got - want).max() < 0.02, (got, want)
    sky = linear_to_srgb(np.asarray(SKY))
    assert np.abs(want - sky).max() > 0.1  # distinguishable from the first bounce's sky
    assert np.abs(np.median(out["image"][seen & (kind == 0) & ~mirror][:, :3], axis=0) - sky).max() < 0.02
    # The mirror's own points never stand where the box shows, and take none of its pixels (many of
    # them lie on the spheres' rims, where tiny cameras fall back to the environment either way).
    box = seen & (kind == 1)
    assert (mirror & box).sum() <= 0.05 * box.sum()
    alone = path_renderer.render(replace(inp, self_reflection=False), aov=True)
    box_px = np.isfinite(out["position"][box][:, 0]).sum()
    assert box_px >= 0.95 * np.isfinite(alone["position"][box][:, 0]).sum() > 10


def test_self_reflection_off_draws_one_bounce(renderer):
    out = renderer.render(two_spheres(self_reflection=False), aov=True)
    assert out["stats"].mirror_points == 0 and out["stats"].self_reflection_px == 0
    assert out["stats"].leave_out["no_mirror_points"]


def test_a_lone_convex_mirror_gets_no_points(path_renderer):
    inp = two_spheres()
    inp = replace(inp, reflectors=inp.reflectors[:1], occluders=inp.occluders[::2])
    out = path_renderer.render(inp, aov=True)
    assert out["stats"].mirror_points == 0 and out["stats"].second_hits == 0
    assert out["stats"].self_reflection_px == 0


def test_a_concave_bowl_shows_itself(renderer):
    v, f, n = S.bowl_reflector()
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 20000, S.translation(0.0, 0.0, 1.5))
    inp = S.inputs((v, f, n), [(src, BOX)], eye=(0, -3.5, 3.0), target=(0, 0, 0), background=SKY)
    out = renderer.render(inp, aov=True)
    assert out["stats"].mirror_points > 0
    assert out["stats"].self_reflection_px > 200


@pytest.mark.cycles
@pytest.mark.slow
def test_the_torus_shows_its_inner_wall_where_cycles_does(blank_file, gpu_info, tmp_path):
    """The chrome torus example against Cycles' geometry pass: where the torus' reflected ray meets the
    torus again, C3RC shows the torus' own points, and the rod through its hole does not show through
    them (the mirror's points and a diffuse object's do not blend: measured 19 % of those pixels
    before, against 0.5 % now)."""
    from pathlib import Path

    from blend_helpers import build_example

    from c3rc_reflections.addon.cli.render import open_scene, render_scene
    from c3rc_reflections.addon.dev.compare import passes
    from c3rc_reflections.addon.dev.compare.pipeline import resolve_view
    from c3rc_reflections.addon.dev.compare.scene_state import edits
    from c3rc_reflections.addon.ui import properties

    blend = build_example("chrome_torus", tmp_path)
    with properties.registered():
        open_scene(str(blend))
        view = resolve_view(None, None, None, None)
        with edits() as log:
            passes.common_settings(log, view)
            offset = passes.position_offset(view)
            passes.cycles_settings(log, 1, filter_width=0.01)
            passes.geometry_setup(log, view, offset, cycles=True)
            raw, _ = passes.render_linear(Path(tmp_path))
        geo = passes.decode_geometry(raw, offset)
        args = {"camera": view.camera.name, "resolution": f"{view.size[0]}x{view.size[1]}"}
        out = render_scene(**args, aov=True)
    sees_itself = geo.kind == passes.KIND_REFLECTOR
    assert sees_itself.sum() > 200
    mirror, obj = out["self_reflection"], np.isfinite(out["position"][..., 0])
    assert (mirror & sees_itself).sum() >= 0.85 * sees_itself.sum()
    assert (obj & sees_itself).sum() <= 0.03 * sees_itself.sum()


def test_mirror_points_over_the_gpu_budget_leave_one_bounce_not_an_error(gpu_info):
    from c3rc_reflections.addon.core.budget import GPU_BYTES_PER_POINT
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    inp = two_spheres()
    box = inp.sources[0]
    need = GPU_BYTES_PER_POINT * (len(box.positions) + box.tree.n_nodes)
    r = ReflectionRenderer(budget_mb=1.5 * need / 2**20, forward_path="vertex")  # the box fits, mirrors not
    out = r.render(inp, aov=True)
    r.free()
    assert out["stats"].mirror_points_over_budget == 2
    assert out["stats"].self_reflection_px == 0
    assert np.isfinite(out["position"][..., 0]).sum() > 50  # the box still shows


def _corner_reflector(tilt_deg=45.0, nx=4, ns=2):
    """Two flat faces meeting at a concave crease along x (each tilted ``tilt_deg`` up from the
    floor, 90 degrees apart at 45): each shows the other, down to the crease, where the second hit
    lies as close to the first as we like. Coarse triangles (edges about 0.5-0.7)."""
    c, s_ = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    xs, ss = np.linspace(-1.0, 1.0, nx + 1), np.linspace(0.0, 1.0, ns + 1)
    verts, faces, normals = [], [], []
    for side in (-1.0, 1.0):  # side -1: the face toward -y, its normal toward +y and up
        base = len(verts)
        for s in ss:
            for x in xs:
                verts.append((x, side * s * c, s * s_))
                normals.append((0.0, -side * s_, c))
        for j in range(ns):
            for i in range(nx):
                a = base + j * (nx + 1) + i
                b, d, e = a + 1, a + nx + 1, a + nx + 2
                faces += [(a, e, b), (a, d, e)] if side < 0 else [(a, b, e), (a, e, d)]
    return np.array(verts), np.array(faces), np.array(normals)


def _corner_exact(inp, tilt_deg=45.0):
    """Per pixel: whether the ray meets a face and its reflection the other one (within both), and
    the distance between the two hits."""
    c, s_ = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    best_t = np.full(d.shape[:2], np.inf)
    second = np.full(d.shape[:2], np.inf)
    for side in (-1.0, 1.0):
        n = np.array([0.0, -side * s_, c])
        t = -(o @ n) / np.where(np.abs(d @ n) > 1e-12, d @ n, np.nan)
        x = o + t[..., None] * d
        s = x[..., 2] / s_
        inside = np.isfinite(t) & (t > 0) & (np.abs(x[..., 0]) <= 1.0) & (s >= 0.0) & (s <= 1.0)
        first = inside & (t < best_t)
        r = d - 2.0 * (d @ n)[..., None] * n
        m = np.array([0.0, side * s_, c])  # the other face's normal
        t2 = -(x @ m) / np.where(np.abs(r @ m) > 1e-12, r @ m, np.nan)
        x2 = x + t2[..., None] * r
        s2 = x2[..., 2] / s_
        meets = (t2 > 1e-9) & (np.abs(x2[..., 0]) <= 1.0) & (s2 >= 0.0) & (s2 <= 1.0)
        best_t = np.where(first, t, best_t)
        second = np.where(first, np.where(meets, t2, np.inf), second)
    return np.isfinite(best_t), second


def test_a_concave_crease_shows_its_other_side_down_to_the_crease(path_renderer):
    # The self gap (core/contract.py) must stay far below a base edge: near the crease the second hit
    # lies closer to the first than any edge (culling from half an edge on, as before, lost that band).
    v, f, n = _corner_reflector()
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 20000, S.translation(3.0, 3.0, 0.0))
    inp = S.inputs((v, f, n), [(src, BOX)], eye=(0.25, -0.35, 3.2), target=(0.0, 0.0, 0.3), background=SKY)
    out = path_renderer.render(inp, aov=True)
    seen, t2 = _corner_exact(inp)
    expected = seen & np.isfinite(t2)
    near = expected & (t2 < 0.3)  # under half the longest base edge (0.71)
    assert near.sum() > 300 and expected.sum() > 3000
    mirror = out["self_reflection"]
    # measured 0.999 (0.968 with the earlier gap of 0.01 edges + 0.5 spacings, 0 culling from half an edge)
    assert (mirror & near).sum() >= 0.98 * near.sum(), (mirror & near).sum() / near.sum()
    assert (mirror & expected).sum() >= 0.95 * expected.sum()


def _bowl_second_hits(inp: FrameInputs, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
    """Per pixel (row 0 at the top), in float64: the eye ray meets the bowl's front side before the
    box, and the ray reflected there (the smooth normal, tilted as Cycles does where its mirror
    would point into the surface) meets the bowl again before the box."""
    from c3rc_reflections.addon.core.mirror_bvh import build_bvh, intersect
    from c3rc_reflections.addon.core.valid_reflection import valid_reflection_normal

    r = inp.reflectors[0]
    v, f, n = (np.asarray(x, np.float64) for x in (r.vertices, r.faces, r.normals))
    f = f.astype(np.int64)
    bvh = build_bvh(v, f)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    shape = o.shape[:2]
    o, d = o.reshape(-1, 3), d.reshape(-1, 3)
    t1, tri1, uv1 = intersect(bvh, v, f, o, d)
    first = np.isfinite(t1) & (t1 < raytrace.hit_box(o, d, box_lo, box_hi))
    i = np.flatnonzero(first)
    w = np.c_[1 - uv1[i].sum(1), uv1[i]]
    nn = np.einsum("ij,ijk->ik", w, n[f[tri1[i]]])
    nn /= np.linalg.norm(nn, axis=1, keepdims=True)
    tri = v[f[tri1[i]]]
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # the winding's side is the front
    front = np.einsum("ij,ij->i", face, d[i]) < 0
    i, nn, ng = i[front], nn[front], face[front] / np.linalg.norm(face[front], axis=1, keepdims=True)
    nn = valid_reflection_normal(ng, -d[i], nn)  # as Cycles tilts a smooth normal at grazing views
    x = o[i] + t1[i, None] * d[i]
    rr = d[i] - 2 * np.einsum("ij,ij->i", d[i], nn)[:, None] * nn
    t2, _, _ = intersect(bvh, v, f, x, rr, t_min=1e-6, skip=tri1[i])
    hit = np.isfinite(t2) & (t2 < raytrace.hit_box(x, rr, box_lo, box_hi))
    out = np.zeros(len(o), bool)
    out[i[hit]] = True
    return out.reshape(shape)


def test_the_compute_path_traces_the_bowl_in_itself_where_exact_rays_meet_it(gpu_info, monkeypatch):
    """The concave bowl's second hits (pass 1c): where its reflected rays focus, one sample of its own
    points spans hundreds of pixels (the example's band: 5 % of the pixels where it sees itself
    showed the cube or the sky). Traced, they match float64 rays but at the region's edges."""
    from scipy import ndimage

    from c3rc_reflections.addon.gpu import renderer as R
    from c3rc_reflections.addon.gpu.compute_forward import supported

    if not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (its compute images store one channel)")
    v, f, n = S.bowl_reflector()
    at = np.array([0.25, 0.0, 1.7])
    src = S.source("cube", *BOX, (0.9, 0.4, 0.05), 20000, S.translation(*at))
    inp = S.inputs((v, f, n), [(src, BOX)], eye=(0.0, -3.0, 4.5), target=(0.0, 0.0, 0.6), background=SKY)
    expected = _bowl_second_hits(inp, at - 0.3, at + 0.3)
    assert expected.sum() > 2000
    edge = expected ^ ndimage.binary_erosion(expected, border_value=1)
    outside = ~ndimage.binary_dilation(expected)
    r = R.ReflectionRenderer(forward_path="compute")
    try:
        out = r.render(inp, aov=True)
    finally:
        r.free()
    monkeypatch.setattr(R, "SECOND_HITS", False)  # the mirror's own points instead
    r = R.ReflectionRenderer(forward_path="compute")
    try:
        points_only = r.render(inp, aov=True)
    finally:
        r.free()
    mirror = out["self_reflection"]
    inner = expected & ~edge
    assert (mirror & inner).sum() >= 0.995 * inner.sum(), (mirror & inner).sum() / inner.sum()
    assert (mirror & outside).sum() <= 0.005 * expected.sum()
    assert abs(out["stats"].second_hits - expected.sum()) <= 0.02 * expected.sum()
    assert out["stats"].mirror_points == 0  # traced instead of drawn
    # Its own points miss some of it, and grow past its edges.
    assert points_only["stats"].second_hits == 0 and points_only["stats"].mirror_points > 0
    assert (points_only["self_reflection"] & inner).sum() < (mirror & inner).sum()


# A small sphere in front of a large one: the large one's middle is hidden behind the small one.
FRONT_AT, FRONT_R = np.array([0.0, -1.0, 0.0]), 0.6
BACK_AT, BACK_R = np.array([0.3, 1.5, 0.2]), 1.3


@pytest.mark.parametrize("box_at", [(0.0, 0.3, 0.0), (0.9, 0.0, 0.3)])
def test_a_mirror_hidden_behind_another_shows_nothing_through_it(path_renderer, box_at):
    """The back sphere's middle, hidden behind the front sphere, reflects a box between the two; its
    cameras face the eye, so without a visibility test their splats land on the front sphere's pixels
    (12 % of them showed the box where exact rays see the sky). One bounce here (self-reflection off):
    what each pixel's nearest mirror reflects, against exact rays."""
    path = path_renderer.forward_path
    box_at = np.asarray(box_at)
    front, back = _sphere(FRONT_AT, FRONT_R), _sphere(BACK_AT, BACK_R)
    src = S.source("box", *BOX, (0.1, 0.8, 0.1), 40000, S.translation(*box_at))
    inp = FrameInputs(
        view_matrix=look_at((0.0, -5.0, 0.4), (0.0, 0.0, 0.0)),
        projection_matrix=perspective(np.radians(45.0), 1.0, 0.05, 100.0),
        viewport=(192, 192),
        reflectors=[Reflector("Front", *front), Reflector("Back", *back)],
        sources=[src],
        occluders=[Occluder(*front[:2]), Occluder(*back[:2]), Occluder(BOX[0] + box_at, BOX[1])],
        background=SKY,
        hole_radius=0,
        self_reflection=False,
    )
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    tf, tb = raytrace.hit_sphere(o, d, FRONT_AT, FRONT_R), raytrace.hit_sphere(o, d, BACK_AT, BACK_R)
    lo, hi = box_at - 0.3, box_at + 0.3  # BOX is 0.6 wide
    t = np.minimum(tf, tb)
    seen = np.isfinite(t) & (t < raytrace.hit_box(o, d, lo, hi))
    centre = np.where((tf <= tb)[..., None], FRONT_AT, BACK_AT)
    x = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    n = (x - centre) / np.linalg.norm(x - centre, axis=-1, keepdims=True)
    r = d - 2 * np.sum(d * n, -1, keepdims=True) * n
    box = seen & np.isfinite(raytrace.hit_box(x + 1e-6 * r, r, lo, hi))
    on_front = seen & (tf <= tb)
    shows = np.isfinite(path_renderer.render(inp, aov=True)["position"][..., 0])
    wrong = (shows & on_front & ~box).sum()
    # Left: a silhouette pixel's splat dilation (about a pixel on the vertex path's fixed squares).
    assert wrong <= {"compute": 5, "vertex": 40}[path], wrong
    on_back = seen & (tb < tf)
    if (box & on_back).sum():  # the back sphere's visible part still shows the box where it should
        assert (shows & box & on_back).sum() >= 0.9 * (box & on_back).sum()


def _wall(x: float, inward: float, length=12.0, half_height=3.0, n=4):
    """A mirror wall in the plane x (a grid of n x n quads along y in [0, length]), facing +x or -x."""
    y, z = np.meshgrid(np.linspace(0.0, length, n + 1), np.linspace(-half_height, half_height, n + 1))
    v = np.c_[np.full(y.size, x), y.ravel(), z.ravel()]
    k = np.arange((n + 1) * n).reshape(n, n + 1)[:, :n].ravel()
    quads = np.c_[k, k + 1, k + n + 2, k + n + 1]
    f = np.r_[quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    if fn[0, 0] * inward < 0:
        f = f[:, [0, 2, 1]]
    return v, f, np.tile([inward, 0.0, 0.0], (len(v), 1))


def corridor(glossy_bounces: int, size=(160, 120)) -> FrameInputs:
    """Two facing mirrors 1 apart and 12 long under a sky, seen from between them: a ray reflects from
    wall to wall, the more times the more it slants, until it leaves at the far end or over the top."""
    walls = [_wall(-0.5, 1.0), _wall(0.5, -1.0)]
    box = S.source("box", *BOX, (0.8, 0.2, 0.1), 2000, S.translation(0.0, -5.0, 0.0))  # behind the eye
    return FrameInputs(
        view_matrix=look_at((0.0, -0.2, 0.0), (0.0, 1.0, 0.0)),
        projection_matrix=perspective(np.radians(70.0), size[0] / size[1], 0.05, 100.0),
        viewport=size,
        reflectors=[Reflector(f"wall{i}", *w) for i, w in enumerate(walls)],
        sources=[box],
        occluders=[Occluder(w[0], w[1]) for w in walls],
        background=SKY,
        hole_radius=0,
        glossy_bounces=glossy_bounces,
    )


def _mirror_hits(inp: FrameInputs, most: int = 16) -> np.ndarray:
    """Per pixel (row 0 at the top), in float64: how many times its exact path meets a mirror."""
    from c3rc_reflections.addon.core.mirror_bvh import build_bvh, intersect

    v = np.concatenate([r.vertices for r in inp.reflectors])
    offsets = np.cumsum([0] + [len(r.vertices) for r in inp.reflectors])[:-1]
    f = np.concatenate([r.faces + o for r, o in zip(inp.reflectors, offsets, strict=True)]).astype(np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    bvh = build_bvh(v, f)
    o, d = raytrace.pixel_rays(inp.view_proj, inp.viewport)
    shape = o.shape[:2]
    o, d = o.reshape(-1, 3).astype(np.float64), d.reshape(-1, 3).astype(np.float64)
    count = np.zeros(len(o), np.int64)
    skip = np.full(len(o), -1, np.int64)
    live = np.ones(len(o), bool)
    for _ in range(most):  # bounces, vectorised over the pixels
        t, tri, _uv = intersect(bvh, v, f, o, d, t_min=1e-9, skip=skip)
        live &= np.isfinite(t)
        count += live
        n = fn[np.where(live, tri, 0)]
        o = np.where(live[:, None], o + np.where(live, t, 0.0)[:, None] * d, o)
        d = np.where(live[:, None], d - 2.0 * np.einsum("ij,ij->i", d, n)[:, None] * n, d)
        skip = np.where(live, tri, -1)
    return count.reshape(shape)


def test_the_traced_hits_follow_the_path_to_cycles_glossy_bounce_limit(gpu_info):
    """Where the mirror sees itself more than once (facing mirrors, a tube's inside), the traced hit
    reflects on from mirror to mirror as Cycles' path does: it scatters at most glossy_bounces times,
    and the hit after that takes the world as direct light along its reflected ray. So a path of up
    to glossy_bounces + 1 mirror hits shows the sky, a longer one black (one bounce further, as
    before, showed the sky there)."""
    from scipy import ndimage

    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("Blender 4.5 draws with the vertex path only (its compute images store one channel)")
    hits = _mirror_hits(corridor(2))
    # Away from the edges between pixels of different counts (where a pixel's centre decides).
    same = np.ones(hits.shape, bool)
    for k in np.unique(hits):
        region = hits == k
        same &= ~(ndimage.binary_dilation(region) & ~region) | region
        same &= ~(region & ~ndimage.binary_erosion(region, border_value=1))
    for limit in (2, 4):
        r = ReflectionRenderer(forward_path="compute")
        try:
            out = r.render(corridor(limit), aov=True)
        finally:
            r.free()
        lit = out["image"][..., :3].max(axis=-1) > 0.05
        beyond, within = same & (hits > limit + 1), same & (hits >= 2) & (hits <= limit + 1)
        assert beyond.sum() > 500 and within.sum() > 500, (limit, beyond.sum(), within.sum())
        assert (~lit & beyond).sum() >= 0.97 * beyond.sum(), (limit, (~lit & beyond).sum() / beyond.sum())
        assert (lit & within).sum() >= 0.97 * within.sum(), (limit, (lit & within).sum() / within.sum())


def test_the_next_frame_shows_no_hit_of_the_last(gpu_info):
    """A frame without second hits after one with them is the frame a fresh renderer draws: the
    traced hits' images are cleared between frames (only the pixels written, on the compute path)."""
    from c3rc_reflections.addon.gpu.compute_forward import supported
    from c3rc_reflections.addon.gpu.renderer import ReflectionRenderer

    if not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    inp = S.torus_beside_a_box()
    kept, fresh = ReflectionRenderer(forward_path="compute"), ReflectionRenderer(forward_path="compute")
    try:
        assert kept.render(inp)["stats"].second_hits > 100
        inp.self_reflection = False
        after = kept.render(inp)
        alone = fresh.render(inp)
    finally:
        kept.free()
        fresh.free()
    assert after["stats"].second_hits == 0
    assert np.array_equal(after["image"], alone["image"])
