"""The compute path's last passes on hand-made splat records. The accumulation (forward_accumulate.comp.glsl)
against the float64 kernel: every pixel whose centre lies in a splat's ellipse gets its weight, over
ellipses of every size, shape and angle, some off the image's edges (it visits each ellipse's row
spans, not its bounding box). The resolve (forward_resolve.comp.glsl): a pixel under half weight
shows only inside a crack (enough covered neighbours), never along a silhouette, and never where no
splat reaches its centre."""

import numpy as np
import pytest

pytestmark = pytest.mark.gpu


# The records' push-back depth: float bits 0x3F000000, the kind bit (the lowest) 0, a diffuse point's.
DEPTH = 0.5
FIXED = 65536.0  # forward_accumulate.comp.glsl's fixed point of the weights


def _accumulate(
    rows: dict[str, np.ndarray],
    size: tuple[int, int],
    cols: int,
    positions: bool,
    window: tuple[int, int, int, int] | None = None,
) -> object:
    """The accumulation pass (forward_accumulate) over hand-made splat records (``rows``: the four
    record images' rows) on a front surface at DEPTH everywhere: the sums' R32UI image of ``window``
    (x, y, width, height; default the whole image, as sums_window gives it), laid out in ``cols``
    columns (accum_layout)."""
    import gpu

    from c3rc_reflections.addon.gpu.compute_forward import RECORD_SHIFT, accumulate, sums_size, supported
    from c3rc_reflections.addon.gpu.targets import texture_rgba32f

    if not supported():
        pytest.skip("the compute path needs Blender 5.0 or newer")
    w, h = size
    n = len(rows["rec_geo"])
    width = 1 << RECORD_SHIFT
    assert n <= width
    rec = {k: texture_rgba32f(v, width)[0] for k, v in rows.items()}
    depth_img = gpu.types.GPUTexture((w, h), format="R32UI")
    depth_img.clear(format="UINT", value=(int(np.float32(DEPTH).view(np.uint32)),))
    counter = gpu.types.GPUTexture((1, 1), format="R32UI")
    counter.clear(format="UINT", value=(n,))
    window = window or (0, 0, w, h)
    accum = gpu.types.GPUTexture(sums_size(window, size, cols), format="R32UI")
    accum.clear(format="UINT", value=(0,))
    accumulate(rec, depth_img, accum, counter, (width, n), cols, positions, window)
    return accum


def _resolve(
    weights: np.ndarray,
    traced: np.ndarray | None = None,
    rect: tuple[int, int, int, int] | None = None,
    cols: int = 4,
    positions: bool = True,
) -> np.ndarray:
    """(H, W) bool: the pixels the resolve shows for these weight sums (row 0 at the bottom). The sums
    are made by the accumulation pass itself, from one splat record a pixel: a point-sized ellipse on
    its centre (the kernel is 1 there) with the pixel's weight and colour 0.5. ``traced`` (H, W) bool:
    where the mirror's traced second hit (colour 0.25, position 0.75) was found. ``rect`` (x, y, width,
    height): resolve only those pixels (the reflectors' screen rectangle); the others keep the images'
    prior content (colour 0.125, position 0.375 here). ``cols``: the sums' layout (accum_layout).
    ``positions`` False: the frame reads no positions, so the passes sum and write none."""
    import gpu

    from c3rc_reflections.addon.gpu.compute_forward import read_texture, resolve, sums_window
    from c3rc_reflections.addon.gpu.targets import texture_rgba32f

    h, w = weights.shape
    rx, ry, rw, rh = rect if rect is not None else (0, 0, w, h)
    window = sums_window((rx, ry, rw, rh), (w, h))  # the rectangle and its ring of neighbours
    ys, xs = np.nonzero(weights > 0)
    n = len(xs)
    ones = np.ones(n)
    accum = _accumulate(
        {
            "rec_geo": np.c_[xs + 0.5, ys + 0.5, DEPTH * ones, weights[ys, xs]],
            "rec_ell": np.c_[16.0 * ones, 0.0 * ones, 16.0 * ones, ones],  # 0.25 px across
            "rec_col": np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, 0.0 * ones],
            "rec_pos": np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, ones],
        },
        (w, h),
        cols,
        positions,
        window,
    )
    color = gpu.types.GPUTexture((w, h), format="RGBA32F")
    position = gpu.types.GPUTexture((w, h), format="RGBA32F")
    color.clear(format="FLOAT", value=(0.125,) * 4)
    position.clear(format="FLOAT", value=(0.375,) * 4)
    hit = np.zeros((h, w), bool) if traced is None else traced
    self_color = texture_rgba32f(np.where(hit[..., None], [0.25, 0.25, 0.25, 1.0], 0.0).reshape(-1, 4), w)[0]
    self_pos = texture_rgba32f(np.where(hit[..., None], [0.75, 0.75, 0.75, 1.0], 0.0).reshape(-1, 4), w)[0]
    images = {"color_out": color, "position_out": position, "self_color": self_color, "self_pos": self_pos}
    resolve(accum, cols, window, (rx, ry, rw, rh), (w, h), positions, images)
    out = read_texture(color)
    pos = read_texture(position)
    inside = np.zeros((h, w), bool)
    inside[ry : ry + rh, rx : rx + rw] = True
    reached = inside  # the resolve writes the rectangle's pixels, no other
    assert np.array_equal(out[~reached], np.full((np.count_nonzero(~reached), 4), 0.125, np.float32))
    assert np.array_equal(pos[~reached], np.full((np.count_nonzero(~reached), 4), 0.375, np.float32))
    out, pos = out * reached[..., None], pos * reached[..., None]
    shown = out[..., 3] > 0.5
    points = shown & (weights > 0) & ~(hit & (weights < 0.5))
    assert np.allclose(out[points][:, :3], 0.5, atol=1e-3)  # filled pixels keep their own colour
    traced_shown = shown & ~points
    assert np.allclose(out[traced_shown][:, :3], 0.25)  # the traced hit, shown as the mirror
    if not positions:  # nothing reads them: the position image is not written
        assert np.array_equal(read_texture(position), np.full((h, w, 4), 0.375, np.float32))
        return shown & inside
    assert np.allclose(pos[points][:, 3], 1.0, atol=1e-3)  # diffuse points won there
    assert np.allclose(pos[points][:, :3], 0.5, atol=1e-3)
    assert np.allclose(pos[traced_shown], [0.75, 0.75, 0.75, 2.0])
    return shown & inside


def test_cracks_fill_and_silhouettes_do_not_grow(gpu_info):
    w = np.zeros((24, 24))
    w[4:20, 4:12] = 1.0  # a covered square, its right edge at column 11
    w[8, 8] = 0.3  # a one-pixel hole inside: 8 covered neighbours -> shown
    w[12, 5:9] = 0.3  # a short crack: its ends have 7 covered neighbours, its inside 6
    w[16, 8] = 0.0  # no splat reaches this centre: stays empty however it is surrounded
    w[4:20, 12] = 0.3  # the silhouette's fringe: 3 covered neighbours -> stays empty
    w[2, 2] = 0.3  # a lone fringe pixel outside
    shown = _resolve(w)
    assert shown[8, 8]
    assert shown[12, 5] and shown[12, 8] and not shown[12, 6] and not shown[12, 7]
    assert not shown[16, 8]
    assert not shown[4:20, 12].any() and not shown[2, 2]
    expected = w >= 0.5  # and nothing else shows
    expected[8, 8] = expected[12, 5] = expected[12, 8] = True
    assert np.array_equal(shown, expected)


def test_a_pixel_the_splats_leave_empty_shows_the_traced_second_hit(gpu_info):
    """Where a diffuse splat's fringe wins a pixel's visibility with under half weight, the mirror's
    traced second hit there shows (as the mirror: position w 2); where it has full weight, it stays."""
    w = np.zeros((16, 16))
    w[2:14, 2:8] = 1.0
    w[2:14, 8] = 0.3  # the fringe
    traced = np.zeros((16, 16), bool)
    traced[2:14, 5:12] = True  # the mirror's second hit behind the object and beside it
    shown = _resolve(w, traced)
    assert shown[2:14, 2:12].all()  # the object where it has weight, then the traced hit
    assert not shown[:2].any() and not shown[14:].any() and not shown[:, 12:].any()


def test_only_the_reflectors_rectangle_is_resolved(gpu_info):
    """Pass 3 runs over the reflectors' screen rectangle (the composite reads no other pixel): inside
    it, the same pixels show as when the whole viewport is resolved; outside, the images keep what
    they held. Its sums are those of the rectangle and its ring of neighbours (sums_window): the
    ring decides whether a pixel on its edge lies in a crack."""
    rng = np.random.default_rng(3)
    w = np.where(rng.random((40, 48)) < 0.6, rng.choice([0.3, 1.0], (40, 48)), 0.0)
    traced = rng.random((40, 48)) < 0.3
    whole = _resolve(w, traced)
    rect = (9, 5, 19, 22)  # not a multiple of the 8 x 8 work groups
    part = _resolve(w, traced, rect)
    x, y, rw, rh = rect
    assert part[y : y + rh, x : x + rw].any()
    assert np.array_equal(part[y : y + rh, x : x + rw], whole[y : y + rh, x : x + rw])


def test_a_crack_on_the_rectangles_edge_fills_from_neighbours_outside_it(gpu_info):
    """A one-pixel hole on the rectangle's edge has 8 covered neighbours, 3 of them outside the
    rectangle: their sums are kept (sums_window's ring), so it fills as when the whole is resolved."""
    w = np.zeros((24, 24))
    w[4:20, 4:20] = 1.0
    w[10, 9] = 0.3  # the hole: row 10, column 9
    # the hole on the rectangle's left, bottom, right and top edges
    for rect in ((9, 5, 8, 10), (3, 10, 12, 6), (2, 5, 8, 10), (5, 3, 10, 8)):
        assert _resolve(w, None, rect)[10, 9]
    assert _resolve(w)[10, 9]


@pytest.mark.parametrize("cols", [2, 8, 1])
def test_every_layout_of_the_sums_resolves_the_same(gpu_info, cols):
    """A viewport too wide (or too tall) for the 4 x 2 block of sums a pixel gets another layout
    (accum_layout); the pixels shown, their colours and positions are the same."""
    rng = np.random.default_rng(5)
    w = np.where(rng.random((20, 28)) < 0.7, rng.choice([0.3, 1.0], (20, 28)), 0.0)
    traced = rng.random((20, 28)) < 0.3
    assert np.array_equal(_resolve(w, traced, cols=cols), _resolve(w, traced))


def test_a_frame_that_reads_no_positions_shows_the_same_pixels(gpu_info):
    """The viewport reads colours only: without positions, passes 2 and 3 skip their sums (most of
    pass 2's atomics) and pass 3 writes none, and the pixels shown and their colours do not change."""
    rng = np.random.default_rng(7)
    w = np.where(rng.random((20, 28)) < 0.7, rng.choice([0.3, 1.0], (20, 28)), 0.0)
    traced = rng.random((20, 28)) < 0.3
    assert np.array_equal(_resolve(w, traced, positions=False), _resolve(w, traced))


def test_the_layout_of_the_sums_fits_the_gpus_images():
    from c3rc_reflections.addon.gpu.compute_forward import accum_layout

    assert accum_layout(4096, 2160, 16384) == 4  # a 4 x 2 block a pixel
    assert accum_layout(5120, 2880, 16384) == 2  # a 5K viewport: 2 x 4
    assert accum_layout(10000, 2000, 16384) == 1  # 1 x 8
    assert accum_layout(2000, 10000, 16384) == 8  # 8 x 1
    with pytest.raises(RuntimeError, match="too large for the compute path"):
        accum_layout(7680, 4320, 16384)  # 8K: no layout fits


def _ellipses(n: int, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) centres (px) and (n, 3) inverse covariances (xx, xy, yy): semi-axes 0.2-20 px, aspect
    up to 50, any angle; some centres past the image's edges."""
    xy = rng.uniform(-6.0, size + 6.0, (n, 2))
    major = 10.0 ** rng.uniform(-0.7, 1.3, n)
    minor = major / 10.0 ** rng.uniform(0.0, 1.7, n)
    angle = rng.uniform(0.0, np.pi, n)
    c, s = np.cos(angle), np.sin(angle)
    a, b = 1.0 / major**2, 1.0 / minor**2  # S^-1 = R diag(a, b) R^T
    return xy, np.c_[a * c * c + b * s * s, (a - b) * c * s, a * s * s + b * c * c]


def _kernel_sums(xy: np.ndarray, si: np.ndarray, size: int) -> np.ndarray:
    """(size, size) float64, row 0 at the bottom: per pixel the sum of (1 - d2)^2 over the ellipses
    whose d2 at its centre is below 1."""
    y, x = np.mgrid[0:size, 0:size] + 0.5
    qx, qy = x[None] - xy[:, 0, None, None], y[None] - xy[:, 1, None, None]
    a, b, c = (si[:, k, None, None] for k in range(3))
    d2 = a * qx * qx + 2.0 * b * qx * qy + c * qy * qy
    return np.where(d2 < 1.0, (1.0 - d2) ** 2, 0.0).sum(axis=0)


def test_every_pixel_in_a_splats_ellipse_gets_its_weight(gpu_info):
    size = 64
    xy, si = _ellipses(400, size, np.random.default_rng(7))
    ones = np.ones(len(xy))
    rows = {
        "rec_geo": np.c_[xy, DEPTH * ones, ones],  # weight 1, all on the front surface
        "rec_ell": np.c_[si, ones],
        "rec_col": np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, 0.0 * ones],
        "rec_pos": np.c_[0.5 * ones, 0.5 * ones, 0.5 * ones, ones],
    }
    accum = _accumulate(rows, (size, size), 1, False)  # one column: a pixel's 8 sums in a column
    got = np.asarray(accum.read(), np.uint32).reshape(8 * size, size)[0::8] / FIXED  # the weights
    want = _kernel_sums(xy, si, size)
    assert want.max() > 2.0 and np.count_nonzero(want) > 0.9 * size * size  # the splats overlap
    # Each weight rounds to 1 / FIXED and float32's d2 moves it by about 1e-6: a pixel missed inside
    # an ellipse loses (1 - d2)^2, far more unless its d2 is within 3 % of the edge.
    assert np.abs(got - want).max() < 1e-3
