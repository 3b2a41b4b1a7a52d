"""The C3RC construction in compute (gpu/construct.py, c3rc_construct.comp.glsl) against the float64
reference (core/construction.py): the same cameras from the same triangles, the same counts of what was
left out and why, rays within float32 rounding; stiff cases: degenerate and sliver triangles, zero and
flipped normals, grazing views that Cycles' tilt corrects, a two-sided mesh, the eye within rounding of
a triangle's plane, a mesh far from the origin."""

from dataclasses import replace

import numpy as np
import pytest

from c3rc_reflections.addon.core.construction import CameraMesh, construct_cameras
from c3rc_reflections.addon.core.planar import planar_cameras
from c3rc_reflections.addon.core.valid_reflection import valid_reflection_normal
from c3rc_reflections.addon.dev import shapes

pytestmark = pytest.mark.gpu


def _constructor():
    from c3rc_reflections.addon.gpu.compute_forward import supported

    if not supported():
        pytest.skip("Blender 4.5 builds the cameras in numpy only (no compute path)")
    from c3rc_reflections.addon.gpu.construct import GPUConstructor

    return GPUConstructor()


def _view(eye, target=(0.0, 0.0, 0.0), size=(256, 256)):
    """A perspective view_proj (column vectors) from ``eye`` to ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    f = target - eye
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = s, u, -f
    view[:3, 3] = -view[:3, :3] @ eye
    n, far, t = 0.05, 1e6, np.tan(np.radians(25))
    proj = np.zeros((4, 4))
    proj[0, 0] = 1 / (t * size[0] / size[1])
    proj[1, 1] = 1 / t
    proj[2, 2] = -(far + n) / (far - n)
    proj[2, 3] = -2 * far * n / (far - n)
    proj[3, 2] = -1
    return proj @ view, size


def _stiff_sphere(rng, offset=0.0):
    """A bumpy sphere with stiff triangles: degenerate ones, zero and flipped normals, normals far from
    the face's (grazing reflections that Cycles' tilt corrects)."""
    v, f = shapes.uv_sphere(1.0, 48, 24)
    v = np.asarray(v, float)
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    v = v * (1 + 0.02 * rng.normal(size=(len(v), 1)))
    n = n + 0.6 * rng.normal(size=n.shape) * (rng.random((len(n), 1)) < 0.1)  # strongly bent normals
    n[rng.choice(len(n), 20, replace=False)] = 0.0  # zero normals
    flip = rng.choice(len(n), 20, replace=False)
    n[flip] = -n[flip]  # normals against the face's
    f = np.asarray(f, np.int64)
    f = np.concatenate([f, [[0, 0, 1], [2, 2, 2]], f[:5, [0, 1, 1]]])  # degenerate triangles
    return v + offset, f, n


def _tilted(built, eye):
    """(N, 3) the corners whose normal Cycles' tilt changed (as build_c3rcs fixes them first)."""
    v = built.cams.v
    fn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    n = built.normals[built.faces[built.cams.tri]]
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(length > 0, n / np.where(length > 0, length, 1), fn[:, None])
    n = np.where((np.einsum("nij,nj->ni", n, fn) < 0)[..., None], -n, n)
    to_eye = eye - v
    to_eye /= np.linalg.norm(to_eye, axis=-1, keepdims=True)
    t = valid_reflection_normal(np.repeat(fn, 3, 0), to_eye.reshape(-1, 3), n.reshape(-1, 3))
    return np.any(t.reshape(n.shape) != n, axis=-1)


def _compare(ref, gpu, eye):
    assert np.array_equal(ref.cams.tri, gpu.cams.tri)
    assert ref.cams.skipped == gpu.cams.skipped
    assert np.array_equal(ref.faces[ref.cams.tri], gpu.faces[gpu.cams.tri])
    assert np.array_equal(ref.cams.v, gpu.cams.v)
    angle = np.linalg.norm(ref.cams.d - gpu.cams.d, axis=-1)
    tilted = _tilted(ref, eye)
    # float32 rays: the GPU's normalize is good to a few 1e-7 (llvmpipe: 3e-6 at worst); Cycles' tilt
    # takes the square root of a difference, which can lose half the digits (sqrt(eps32) = 3.5e-4)
    assert angle[~tilted].max(initial=0) < 1e-5, angle[~tilted].max()
    assert angle[tilted].max(initial=0) < 5e-4, angle[tilted].max()
    # the cubic's data is derived in float64 from v and d (c3rc._coefficients), as the reference's
    assert np.array_equal(ref.cams.L, gpu.cams.L) and gpu.cams.coef_a.dtype == np.float64


@pytest.mark.parametrize("offset", [0.0, 1e4])
@pytest.mark.parametrize("eye", [(0.3, -4.0, 1.2), (1.5, 0.2, 0.4)])
def test_gpu_cameras_are_the_reference_cameras(gpu_info, offset, eye):
    rng = np.random.default_rng(3)
    v, f, n = _stiff_sphere(rng, offset)
    eye = np.asarray(eye) + offset
    vp, size = _view(eye, (offset, offset, offset))
    meshes = [CameraMesh(v, f, n)]
    ref = construct_cameras(meshes, eye, vp, size, 0.5)
    gpu = _constructor()(meshes, eye, vp, size, 0.5)
    s = ref.cams.skipped
    # the stiff cases occur (else the test tests less than it says)
    assert s["degenerate"] == 7 and s["backfacing"] > 500 and s["tilted_normal"] > 0
    assert s["zero_normal"] > 0 and s["flipped_normal"] > 0 and ref.cams.count > 50
    _compare(ref, gpu, eye)


def test_screen_tests_match_the_reference(gpu_info):
    """Triangles off screen, behind the eye and under the footprint floor: the same verdicts."""
    rng = np.random.default_rng(5)
    v, f, n = _stiff_sphere(rng)
    eye = np.array([0.2, -1.6, 0.3])  # close: part of the sphere off screen, part small
    vp, size = _view(eye, (0.9, 0.0, 0.0), (96, 64))
    meshes = [CameraMesh(v, f, n)]
    ref = construct_cameras(meshes, eye, vp, size, 4.0)
    gpu = _constructor()(meshes, eye, vp, size, 4.0)
    assert ref.cams.skipped["off_screen"] > 100 and ref.cams.skipped["small_footprint"] > 10
    _compare(ref, gpu, eye)


def test_two_sided_triangles_turn_to_the_eye(gpu_info):
    """An open hemisphere seen from inside and outside: every triangle mirrors on the eye's side."""
    v, f = shapes.uv_sphere(1.0, 32, 16)
    v = np.asarray(v, float)
    f = np.asarray(f, np.int64)
    f = f[v[f].mean(1)[:, 2] > 0]  # the upper half, open
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    constructor = _constructor()
    for eye in ((0.2, -3.0, 2.5), (0.1, 0.2, 0.3)):
        eye = np.asarray(eye)
        vp, size = _view(eye, (0.0, 0.0, 0.5))
        meshes = [CameraMesh(v, f, n, two_sided=True)]
        ref = construct_cameras(meshes, eye, vp, size, 0.5)
        gpu = constructor(meshes, eye, vp, size, 0.5)
        assert ref.cams.skipped["backfacing"] == 0 and ref.cams.count > 50
        _compare(ref, gpu, eye)


def test_eye_within_rounding_of_a_plane_is_decided_in_float64(gpu_info):
    """Large triangles whose plane passes within float32 rounding of the eye, on either side of it or
    through it: float32 cannot tell the side, the float64 reference does."""
    eye = np.array([0.0, -5.0, 0.0])
    heights = [0.0, 1e-12, -1e-12, 1e-9, -1e-9, 1e-7, -1e-7]  # the eye's height above each plane
    v, f, n = [], [], []
    for k, h in enumerate(heights):
        x = 3.0 * k - 9.0
        quad = np.array([[x, 0.0, -h], [x + 2.0, 0.0, -h], [x + 2.0, 4.0, -h], [x, 4.0, -h]])
        f += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
        v.append(quad)
        n.append(np.tile([0.0, 0.0, 1.0], (4, 1)))
    v, f, n = np.concatenate(v), np.asarray(f), np.concatenate(n)
    vp, size = _view(eye, (0.0, 2.0, 0.0))
    meshes = [CameraMesh(v, f, n)]
    ref = construct_cameras(meshes, eye, vp, size, 0.0)
    constructor = _constructor()
    gpu = constructor(meshes, eye, vp, size, 0.0)
    assert constructor.unsure >= 8  # the heights up to 1e-9: float32 cannot tell their side
    assert ref.cams.skipped["eye_on_plane"] >= 2 and ref.cams.skipped["backfacing"] >= 2
    assert ref.cams.count >= 2  # the planes just below the eye face it
    _compare(ref, gpu, eye)
    from c3rc_reflections.addon.core.lod import pixels_per_bary
    from c3rc_reflections.addon.core.sweeping import first_fold

    # The per-camera rows follow the cameras, the float64-decided ones included (their own analysis).
    reach = np.array([[0.0, 3.0, 1.0], [1.0, 4.0, -1.0]])
    gpu = constructor(meshes, eye, vp, size, 0.0, reach_points=reach)
    _compare(ref, gpu, eye)
    assert len(gpu.fold) == len(gpu.ppb) == len(gpu.screening) == gpu.cams.count
    np.testing.assert_array_equal(gpu.fold, np.where(np.isfinite(gpu.fold), gpu.fold, np.inf))
    decided = np.isinf(gpu.screening)  # not screened: the float64 ones
    assert np.count_nonzero(decided) >= 2
    few = gpu.cams.subset(decided)
    np.testing.assert_array_equal(gpu.fold[decided], first_fold(few))
    np.testing.assert_array_equal(gpu.ppb[decided], pixels_per_bary(few.v, vp, size))
    # With a footprint threshold none of them meets (edge-on from the eye, as a silhouette's are),
    # the float64 reference still decides them and counts them, and no row is added.
    ref = construct_cameras(meshes, eye, vp, size, 1.0)
    gpu = constructor(meshes, eye, vp, size, 1.0, reach_points=reach)
    assert ref.cams.count == 0 and ref.cams.skipped["small_footprint"] >= 2
    _compare(ref, gpu, eye)
    assert len(gpu.fold) == len(gpu.ppb) == len(gpu.screening) == gpu.cams.count


def test_a_mesh_goes_to_the_gpu_once(gpu_info):
    rng = np.random.default_rng(1)
    v, f, n = _stiff_sphere(rng)
    constructor = _constructor()
    eye = np.array([0.3, -4.0, 1.2])
    vp, size = _view(eye)
    keyed = CameraMesh(v, f, n, key="sphere")
    for k in range(3):  # the eye moves: the mesh stays
        constructor([keyed], eye + 0.1 * k, vp, size, 0.5)
    assert constructor.uploads == 1
    constructor([CameraMesh(v, f, n)], eye, vp, size, 0.5)  # no key: known by its array
    constructor([CameraMesh(v, f, n)], eye, vp, size, 0.5)
    assert constructor.uploads == 2
    moved = v + 1.0
    out = constructor([CameraMesh(moved, f, n)], eye, vp, size, 0.5)  # another array: uploaded
    assert constructor.uploads == 3
    assert np.array_equal(out.cams.v, construct_cameras([CameraMesh(moved, f, n)], eye, vp, size, 0.5).cams.v)


def _rigid(angle, axis, shift):
    """A rotation by ``angle`` about unit ``axis`` and a translation, 4 x 4."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross
    m[:3, 3] = shift
    return m


@pytest.mark.parametrize("two_sided", [False, True])
def test_a_rigidly_moved_shape_stays_on_the_gpu_and_builds_the_reference_cameras(gpu_info, two_sided):
    """A shape key keeps the mesh through rotations and translations: the frame maps the eye and
    the view into the upload's coordinates and the rays back; the cameras are the reference's for
    the moved mesh."""
    rng = np.random.default_rng(2)
    v, f, n = _stiff_sphere(rng)
    constructor = _constructor()
    eye = np.array([0.3, -4.0, 1.2])
    vp, size = _view(eye)
    for k, pose in enumerate(
        [
            np.eye(4),
            _rigid(0.7, (1.0, 2.0, 0.5), (0.3, -0.2, 0.1)),
            _rigid(-2.1, (0.0, 1.0, 1.0), (5e3, 0.0, 0.0)),
        ]
    ):
        moved = v @ pose[:3, :3].T + pose[:3, 3]
        mesh = CameraMesh(
            moved, f, n @ pose[:3, :3].T, two_sided, key=("at", k), shape_key="sphere", pose=pose
        )
        e = eye + pose[:3, 3]
        vp, size = _view(e, pose[:3, 3])
        ref = construct_cameras([replace(mesh, shape_key=None)], e, vp, size, 0.5)
        gpu = constructor([mesh], e, vp, size, 0.5)
        assert constructor.uploads == 1  # the first pose's copy serves the others
        assert ref.cams.count > 50 and ref.cams.skipped["tilted_normal"] > 0
        _compare(ref, gpu, e)
        # the planar verdicts, made once for the first pose, are those of the moved cameras
        face = np.cross(ref.cams.v[:, 1] - ref.cams.v[:, 0], ref.cams.v[:, 2] - ref.cams.v[:, 0])
        corner_n = ref.normals[ref.faces[ref.cams.tri]]
        assert np.array_equal(gpu.planar[gpu.cams.tri], planar_cameras(corner_n, face))


def _tube_inputs(segments=12, two_sided=False):
    """A coarse smooth tube beside a box: tall triangles whose interpolated rays stray (core/refine.py)."""
    import scenes_numpy as S

    from c3rc_reflections.addon.core.frame import FrameInputs, Reflector
    from c3rc_reflections.addon.core.views import look_at, perspective

    v, f, n = shapes.tube(segments)
    box = shapes.box((0.4, 0.4, 0.4))
    src = S.source("box", *box, (0.85, 0.3, 0.1), 20000, S.translation(0.6, -1.0, 0.2))
    return FrameInputs(
        view_matrix=look_at((0.2, -4.5, 2.8), (0.0, 0.0, 0.5)),
        projection_matrix=perspective(np.radians(35.0), 1.0, 0.05, 100.0),
        viewport=(256, 256),
        reflectors=[Reflector("Tube", v, f, n, two_sided=two_sided)],
        sources=[src],
    )


def test_screening_bounds_the_reference_screening(gpu_info):
    """The GPU's refinement screening is never below the float64 bound on the longest edge (so no
    camera that should split escapes the CPU's full bound), and not much above it."""
    from c3rc_reflections.addon.core import frame, refine

    inp = _tube_inputs()
    r = inp.reflectors[0]
    meshes = [CameraMesh(r.vertices, r.faces, r.normals)]
    vp, eye = inp.view_proj, inp.eye
    ref = construct_cameras(meshes, eye, vp, inp.viewport, inp.min_footprint_px)
    gpu = _constructor()(
        meshes, eye, vp, inp.viewport, inp.min_footprint_px, reach_points=frame._reach_points(inp.sources)
    )
    cams = ref.cams
    px, front = refine._screen(cams.v, vp, inp.viewport)
    corner = refine.corner_normals(cams, ref.normals[ref.faces[cams.tri]])
    want = refine._longest_edge_error(cams, corner, eye, px, front, frame._reach(cams, inp.sources))
    want = np.where(refine._area_px(px) >= 4.0 * inp.min_footprint_px, want, 0.0)
    assert np.count_nonzero(want > 0.25) >= 4  # the tube's cameras need the full bound
    assert np.all(gpu.screening >= want), np.min(gpu.screening - want)
    assert np.all(gpu.screening <= 1.01 * want + 1e-3)


@pytest.mark.parametrize("two_sided", [False, True])
def test_a_plan_built_on_the_gpu_is_the_reference_plan(gpu_info, two_sided):
    """plan_frame with the GPU's cameras: the same cameras, refined ones included, the same planar and
    multiple-projection cameras and the same candidate pairs as with numpy's."""
    from c3rc_reflections.addon.core.frame import plan_frame

    inp = _tube_inputs(two_sided=two_sided)
    args = (inp.reflectors, inp.eye, inp.view_proj, inp.viewport, inp.sources)
    ref = plan_frame(*args)
    constructor = _constructor()
    gpu = plan_frame(*args, constructor=constructor, camera_bounds=constructor.camera_bounds)
    assert (
        ref.stats.refined_cameras > 0 and (ref.stats.multi_cameras > 0) == two_sided
    )  # the inside is concave
    # float32 finds a fold where float64 finds none for a few near-parallel refined pieces (as for the
    # constructor's own cameras): flagged, then found beyond reach, so the same cameras solve for more
    # roots; only that count may differ.
    beyond = gpu.stats.multi_beyond_reach - ref.stats.multi_beyond_reach
    assert 0 <= beyond <= 0.2 * gpu.stats.cameras and (beyond == 0 or gpu.stats.refined_cameras > 0), beyond
    same = replace(replace_times(gpu.stats, ref.stats), multi_beyond_reach=ref.stats.multi_beyond_reach)
    assert ref.stats == same
    assert np.array_equal(ref.cams.tri, gpu.cams.tri)
    assert np.allclose(ref.cams.v, gpu.cams.v, rtol=0, atol=1e-12)
    assert np.array_equal(ref.planar, gpu.planar) and np.array_equal(ref.multi, gpu.multi)
    for a, b in zip(ref.sources, gpu.sources, strict=True):
        pairs = [set(zip(x.cam.tolist(), x.start.tolist(), strict=True)) for x in (a, b)]
        assert pairs[0] == pairs[1] and len(pairs[0]) > 0


def replace_times(stats, like):
    """``stats`` with ``like``'s timings (the only fields two plans of one frame may differ in)."""
    return replace(stats, times_ms=like.times_ms)


@pytest.mark.parametrize("offset", [0.0, 1e3])
def test_folds_and_pixels_per_bary_bound_the_reference(gpu_info, offset):
    """Per camera, the GPU's first fold is never after core/sweeping.py's (else a camera that may show
    a point twice would solve for one root) and its pixels per barycentric unit never under
    core/lod.py's (else the level of detail would draw a node coarser than its bound allows), both
    against the float64 analysis of the same cameras, on a concave dish (folds at its focus) and a
    bumpy sphere (none)."""
    from c3rc_reflections.addon.core.lod import pixels_per_bary
    from c3rc_reflections.addon.core.sweeping import first_fold

    v, f = shapes.uv_sphere(1.0, 48, 24)
    v, f = np.asarray(v, float), np.asarray(f, np.int64)
    dish = f[v[f].mean(1)[:, 2] < -0.3]  # a spherical cap, seen from inside: a concave mirror
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    bumpy = _stiff_sphere(np.random.default_rng(2))
    o = np.full(3, offset)
    cases = [
        (CameraMesh(v + o, dish, n, two_sided=True), np.array([0.3, -0.4, 0.6])),
        (CameraMesh(bumpy[0] + o, bumpy[1], bumpy[2]), np.array([0.3, -4.0, 1.2])),
    ]
    constructor = _constructor()
    folds = 0
    for mesh, eye in cases:
        vp, size = _view(eye + o, o - [0.0, 0.0, 0.5])
        gpu = constructor([mesh], eye + o, vp, size, 0.5)
        want_fold, want_ppb = first_fold(gpu.cams), pixels_per_bary(gpu.cams.v, vp, size)
        finite = np.isfinite(want_fold)
        assert np.all(np.isfinite(gpu.fold[finite]))
        # Where float64 finds none, float32 may find one where a ray's side quadratic comes within its
        # rounding of zero (near-parallel rays, the bumpy sphere's bent normals): a camera then solves
        # for more roots than it needs, never fewer.
        extra = np.count_nonzero(np.isfinite(gpu.fold) & ~finite)
        assert extra <= (0.02 if mesh.two_sided else 0.2) * gpu.cams.count, extra
        folds += int(finite.sum())
        assert np.all(gpu.fold[finite] <= want_fold[finite])
        # and not much before it where it matters, within 10 base lengths (beyond, near-parallel rays'
        # folds, whose root the rounding moves far): the bound on the rounding over the slope there, a
        # few percent, a quarter where a tiny triangle lies far from the mesh's centre (the bumpy
        # sphere's poles: its corners' float32 rounding is large against its edges)
        near = finite & (want_fold <= 10 * gpu.cams.L)
        assert np.count_nonzero(near) > 20 or not mesh.two_sided
        low = 0.9 if mesh.two_sided else 0.6
        assert np.all(gpu.fold[near] >= low * want_fold[near]), np.min(gpu.fold[near] / want_fold[near])
        assert np.all(gpu.ppb >= want_ppb) and np.all(gpu.ppb <= want_ppb * 1.001), np.max(want_ppb / gpu.ppb)
    assert folds > 100  # the dish's cameras fold


@pytest.mark.parametrize("offset", [0.0, 1e3])
def test_refined_pieces_bounds_bound_the_reference(gpu_info, offset):
    """The refined pieces' first folds and pixels per barycentric unit (GPUConstructor.camera_bounds):
    as for the constructor's own cameras, the fold never after core/sweeping.py's and the pixels never
    under core/lod.py's, against the float64 analysis of the same pieces, on a concave dish's cameras
    split twice (folds at its focus) and a tube's."""
    from c3rc_reflections.addon.core import refine
    from c3rc_reflections.addon.core.lod import pixels_per_bary
    from c3rc_reflections.addon.core.sweeping import first_fold

    v, f = shapes.uv_sphere(1.0, 48, 24)
    v, f = np.asarray(v, float), np.asarray(f, np.int64)
    dish = f[v[f].mean(1)[:, 2] < -0.3]
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    tube = shapes.tube(12)
    o = np.full(3, offset)
    cases = [
        (CameraMesh(v + o, dish, n, two_sided=True), np.array([0.3, -0.4, 0.6])),
        (CameraMesh(np.asarray(tube[0], float) + o, np.asarray(tube[1]), np.asarray(tube[2])),
         np.array([0.2, -4.5, 2.8])),
    ]  # fmt: skip
    constructor = _constructor()
    folds = 0
    for mesh, eye in cases:
        vp, size = _view(eye + o, o - [0.0, 0.0, 0.5])
        built = constructor([mesh], eye + o, vp, size, 0.0)
        cams = built.cams
        corner = refine.corner_normals(cams, built.normals[built.faces[cams.tri]])
        # Every camera splits (a threshold every bound meets), twice where the budget allows.
        out, n_split = refine.refine_cameras(
            cams, corner, eye + o, vp, size, np.full(cams.count, 3.0),
            min_footprint_px=0.0, max_error_px=-1.0, screened=np.ones(cams.count, bool),
        )  # fmt: skip
        pieces = out.subset(np.arange(cams.count - n_split, out.count))
        assert n_split == cams.count >= 10 and pieces.count >= 4 * n_split, (n_split, pieces.count)
        fold, ppb = constructor.camera_bounds(pieces, vp, size)
        want_fold, want_ppb = first_fold(pieces), pixels_per_bary(pieces.v, vp, size)
        finite = np.isfinite(want_fold)
        folds += int(finite.sum())
        assert np.all(fold[finite] <= want_fold[finite]), np.max(fold[finite] - want_fold[finite])
        extra = np.count_nonzero(np.isfinite(fold) & ~finite)
        assert extra <= 0.05 * pieces.count, extra
        near = finite & (want_fold <= 10 * pieces.L)
        assert np.all(fold[near] >= 0.9 * want_fold[near]), np.min(fold[near] / want_fold[near])
        assert np.all(ppb >= want_ppb) and np.all(ppb <= want_ppb * 1.001), np.max(want_ppb / ppb)
    assert folds > 100  # the dish's pieces fold
    empty = constructor.camera_bounds(pieces.subset(np.zeros(0, np.int64)), vp, size)
    assert empty[0].shape == empty[1].shape == (0,)


@pytest.mark.parametrize("size", [(64, 64), (512, 512)])
def test_the_coarsening_test_sums_what_numpy_sums(gpu_info, size):
    """A dense sphere seen small and large: the GPU's screen-area sums (all of it, and its share in
    triangles under the footprint) are numpy's, so the plan coarsens the same reflectors."""
    from c3rc_reflections.addon.core import reflector_lod
    from c3rc_reflections.addon.core.frame import plan_frame

    inp = _tube_inputs()
    v, f = shapes.uv_sphere(0.6, 128, 64)
    v = np.asarray(v, float) + [0.0, 0.0, 0.6]
    sphere = CameraMesh(v, np.asarray(f, np.int64), (v - [0.0, 0.0, 0.6]) / 0.6, key="dense")
    vp = inp.view_proj
    areas = reflector_lod.screen_areas(sphere.vertices, sphere.faces, vp, size)
    constructor = _constructor()
    total, small = constructor.screen_share(sphere, vp, size, inp.min_footprint_px)
    want_small = areas[areas < inp.min_footprint_px].sum()
    assert total == pytest.approx(areas.sum(), rel=1e-4)
    assert small == pytest.approx(want_small, rel=1e-3, abs=1e-3 * areas.sum())
    coarse = reflector_lod.needs_coarsening(areas, inp.min_footprint_px)
    assert coarse == (size == (64, 64))  # the small view needs the clustered copy, the large not
    reflectors = [
        replace(
            inp.reflectors[0],
            vertices=sphere.vertices,
            faces=sphere.faces,
            normals=sphere.normals,
            key="dense",
        )
    ]
    args = (reflectors, inp.eye, vp, size, inp.sources)
    assert plan_frame(*args, constructor=constructor).stats.coarse_reflectors == int(coarse)
