"""GLSL sources of the add-on and the one place that turns them into GPU shaders.

Each shader is described by a ``GPUShaderCreateInfo`` (every input, output and uniform declared there,
never in the GLSL text, so Blender can cross-compile for OpenGL, Vulkan and Metal). ``ShaderSpec``
lists what one shader declares; shaders are built on first use and cached: building needs a GPU
context, which does not exist at register time in background mode.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache
from itertools import product
from pathlib import Path

from ..addon.core.frame import MIN_KEPT  # c3rc_footprint.glsl's thinned_count; smaller leaves stay whole
from ..addon.core.mirror_bvh import TABLE_SHIFT as MIRROR_BVH_SHIFT
from .blocks import C3RC_FRAME, C3RC_SURFACE, UniformBlock

HERE = Path(__file__).resolve().parent
SOLVER = ("c3rc_lib.glsl", "c3rc_tables.glsl")  # the C3RC projection and its tables, before a main()
# The forward phase's (both paths): the solver, shading, and the base's visibility.
FORWARD_LIB = (
    *SOLVER,
    "c3rc_lamps.glsl",
    "c3rc_light_terms.glsl",
    "c3rc_shading.glsl",
    "c3rc_environment.glsl",
    "c3rc_visible.glsl",
)

_cache: dict[str, object] = {}


@cache
def source(name: str) -> str:
    """Text of ``gpu_shaders/<name>`` (e.g. ``"flat_color.vert.glsl"``)."""
    path = HERE / name
    if not path.is_file():
        raise FileNotFoundError(f"no shader source {name!r} in {HERE}")
    return path.read_text()


# The GPU culling's table layout (gpu/cull.py fills and reads these tables; culling_defines gives the
# shaders the same numbers).
CULL_WIDTH = 1 << 12  # every table and list is 2^12 texels a row (the shaders' SHIFT)
CAM_IN = 10  # per camera into the setup: c = v_0 (w: the bound on t or -1), v_i - c, d_i, the facing base
CAM_TEXELS = 8  # per camera out of it: lo + plane count, hi, the widened base, the widened rays
MAX_PLANES = 16
LOD_TEXELS = 23  # per camera: u, u_min; u_max, b_min, b_max, pixels; t0, scale, log_ratio; 80 table values
# Pass 1a's candidate points an invocation (forward_project.comp.glsl): each reads its pair's row and
# camera once for them.
POINTS_PER_INVOCATION = 4
# Pass 2's invocations a splat record (forward_accumulate.comp.glsl), a power of two: they take the
# pixels of its box in turn. llvmpipe runs a vector's lanes in lockstep, so one lane per record made a
# magnified splat's neighbours wait for it (measured, one process: the torus example's pass 148 ->
# 97 ms, the dish's 138 -> 107; the bench's and the figure's within their noise; 8 lanes: the dish
# 79 ms, the bench's and the teapot's small splats slower).
ACCUMULATE_LANES = 4
assert ACCUMULATE_LANES & (ACCUMULATE_LANES - 1) == 0, "a power of two: the shader shifts by its log2"
SLAB_TEXELS = MAX_PLANES + 2  # per slab hull (MAX_SLABS a camera): lo + plane count, hi, its planes
# c3rc_construct.comp.glsl's verdict on a triangle (gpu/construct.py reads it): a camera, or why not;
# UNSURE: the eye's side of its plane is within float32 rounding (the CPU decides in float64).
CONSTRUCT_CODES = {
    "KEEP": 0,
    "DEGENERATE": 1,
    "EYE_ON_PLANE": 2,
    "BACKFACING": 3,
    "OFF_SCREEN": 4,
    "SMALL": 5,
    "UNSURE": 6,
}
CONSTRUCT_TRI_SHIFT = 10  # 2^10 triangles a row of its tables
SELF_LIST_SHIFT = 12  # forward_self's lists of the pixels to trace and their rays: 2^12 a row


def culling_defines() -> dict[str, str]:
    """The macros the GPU culling's shaders share with Python: the table layout above, the level of
    detail's bins (core/lod.py) and the float64 reference's margins (core/culling.py, core/facing.py)."""
    from ..addon.core.culling import REL_EDGE, REL_EXTENT
    from ..addon.core.facing import BASE_SLACK
    from ..addon.core.lod import BINS
    from ..addon.core.slabs import MAX_SLABS

    ints = {"SHIFT": CULL_WIDTH.bit_length() - 1, "CAM_IN": CAM_IN, "CAM_TEXELS": CAM_TEXELS}
    ints |= {"MAX_PLANES": MAX_PLANES, "LOD_TEXELS": LOD_TEXELS, "BINS": BINS}
    ints |= {"MAX_SLABS": MAX_SLABS, "SLAB_TEXELS": SLAB_TEXELS}
    floats = {"REL_EDGE": REL_EDGE, "REL_EXTENT": REL_EXTENT, "BASE_SLACK": BASE_SLACK}
    return {k: str(int(v)) for k, v in ints.items()} | {k: repr(float(v)) for k, v in floats.items()}


@dataclass(frozen=True)
class ShaderSpec:
    """What one shader declares: sources, vertex inputs, push constants, samplers, varyings."""

    vertex: str  # vertex source file (a compute shader's source); ``vertex_lib`` files come before it
    fragment: str = ""  # empty for a compute shader
    vertex_in: tuple[tuple[str, str], ...] = ()  # (type, name), locations in order
    push: tuple[tuple[str, str], ...] = ()  # (type, name)
    samplers: tuple[str, ...] = ()  # FLOAT_2D samplers, slots in order
    smooth: tuple[tuple[str, str], ...] = ()  # interpolated varyings
    flat: tuple[tuple[str, str], ...] = ()  # not interpolated
    vertex_lib: tuple[str, ...] = ()
    fragment_lib: tuple[str, ...] = ()  # files that come before the fragment source
    frame_block: bool = False  # the forward phase's C3RCFrame uniform block
    block: tuple[UniformBlock, str] | None = None  # another uniform block (slot 0) and its instance
    contract: bool = False  # the projection contract's macros (core.contract)
    view_lut: bool = False  # the view table's range macros (core.view_lut)
    culling: bool = False  # the GPU culling's table layout and the reference's margins (culling_defines)
    images: tuple[tuple[str, str, str, str], ...] = ()  # compute: (format, type, name, READ/WRITE/RW)
    local_size: tuple[int, int, int] | None = None  # set: a compute shader
    defines: tuple[tuple[str, str], ...] = ()  # (macro, value)
    outputs: tuple[str, ...] = ("fragColor",)  # the fragment shader's VEC4 outputs, slots in order

    @property
    def is_compute(self) -> bool:
        return self.local_size is not None

    def create_info(self, name: str) -> object:
        import gpu

        info = gpu.types.GPUShaderCreateInfo()
        if self.contract:
            from ..addon.core.contract import glsl_defines

            for macro, value in glsl_defines().items():
                info.define(macro, value)
        if self.view_lut:
            from ..addon.core.view_lut import LOG2_MAX, LOG2_MIN

            info.define("C3RC_LUT_LOG2_MIN", f"{LOG2_MIN:.6f}")
            info.define("C3RC_LUT_LOG2_MAX", f"{LOG2_MAX:.6f}")
        if self.culling:
            for macro, value in culling_defines().items():
                info.define(macro, value)
        for macro, value in self.defines:
            info.define(macro, value)
        if self.frame_block:
            info.typedef_source(C3RC_FRAME.glsl())
            info.uniform_buf(0, C3RC_FRAME.name, "frame")
        if self.block is not None:
            info.typedef_source(self.block[0].glsl())
            info.uniform_buf(0, self.block[0].name, self.block[1])
        for loc, (kind, attr) in enumerate(self.vertex_in):
            info.vertex_in(loc, kind, attr)
        for kind, constant in self.push:
            info.push_constant(kind, constant)
        for slot, sampler in enumerate(self.samplers):
            info.sampler(slot, "FLOAT_2D", sampler)
        qualifiers = {"READ": {"READ"}, "WRITE": {"WRITE"}, "RW": {"READ", "WRITE"}}
        for slot, (fmt, kind, image, access) in enumerate(self.images):
            info.image(slot, fmt, kind, image, qualifiers=qualifiers[access])
        if self.is_compute:
            info.local_group_size(*self.local_size)
            info.compute_source("".join(source(f) for f in (*self.vertex_lib, self.vertex)))
            return info
        if self.smooth or self.flat:
            iface = gpu.types.GPUStageInterfaceInfo(f"c3rc_{name}_iface")
            for kind, varying in self.smooth:
                iface.smooth(kind, varying)
            for kind, varying in self.flat:
                iface.flat(kind, varying)
            info.vertex_out(iface)
        for slot, out in enumerate(self.outputs):
            info.fragment_out(slot, "VEC4", out)
        info.vertex_source("".join(source(f) for f in (*self.vertex_lib, self.vertex)))
        info.fragment_source("".join(source(f) for f in (*self.fragment_lib, self.fragment)))
        return info


def _reflect_points(fragment: str) -> ShaderSpec:
    """Forward-phase points; ``fragment`` picks what they write: colour or world position."""
    return ShaderSpec(
        "reflect_points.vert.glsl",
        f"reflect_points_{fragment}.frag.glsl",
        vertex_in=(("INT", "slot"),),
        # model: the source's object-to-world matrix; roots: root slots a pair draws (3 where several
        # projections may exist).
        # mirror: 0 a diffuse source; 1 or 2 a reflector's own points, one- or two-sided (self-reflection),
        # of reflector mirror_of.
        push=(
            ("MAT4", "model"),
            ("INT", "roots"),
            ("INT", "mirror"),
            ("INT", "mirror_of"),
            ("FLOAT", "spacing"),
            ("VEC4", "gloss"),
            ("VEC4", "emission"),  # the source's emitted radiance (Source.emission), w 0
        ),
        samplers=(
            "points_tex",
            "colors_tex",
            "cams_tex",
            "pairs_tex",
            "normals_tex",
            "lights_tex",
            "env_tex",
            "shadow_tex",
            "shadow_tab",
            "brdf_tex",
            "gbuf_position",
            "gbuf_face",
        ),
        smooth=(("VEC4", "v_color"), ("VEC3", "v_world")),
        vertex_lib=FORWARD_LIB,
        frame_block=True,
        contract=True,
    )


# The compute path's splat records: centre/depth/weight, ellipse/depth tolerance, colour, position.
RECORD_IMAGES = ("rec_geo", "rec_ell", "rec_col", "rec_pos")


def _records(access: str) -> tuple[tuple[str, str, str, str], ...]:
    return tuple(("RGBA32F", "FLOAT_2D", name, access) for name in RECORD_IMAGES)


# The compute path's projection records (pass 1a to 1b): (t, barycentrics) and (camera, point).
PROJECTION_IMAGES = ("proj_tab", "proj_ids")


def _projections(access: str) -> tuple[tuple[str, str, str, str], ...]:
    return tuple(("RGBA32F", "FLOAT_2D", name, access) for name in PROJECTION_IMAGES)


SPECS: dict[str, ShaderSpec] = {
    # The frame's C3RC construction, one invocation per reflector triangle (gpu/construct.py).
    "c3rc_construct": ShaderSpec(
        "c3rc_construct.comp.glsl",
        push=(
            ("MAT4", "view_proj"),
            ("VEC4", "eye"),
            ("VEC4", "screen"),
            ("INT", "n_tris"),
            ("INT", "two_sided"),
            ("INT", "n_reach"),
        ),  # fmt: skip
        samplers=("tris_tex", "reach_tex"),
        images=(("RGBA32F", "FLOAT_2D", "rays_img", "WRITE"),),
        vertex_lib=("c3rc_valid.glsl", "c3rc_tris.glsl", "c3rc_fold.glsl"),
        defines=(
            ("TRI_SHIFT", str(CONSTRUCT_TRI_SHIFT)),
            *((f"CODE_{k}", str(v)) for k, v in CONSTRUCT_CODES.items()),
        ),
        local_size=(64, 1, 1),
    ),
    "flat_color": ShaderSpec(
        "flat_color.vert.glsl",
        "flat_color.frag.glsl",
        vertex_in=(("VEC2", "pos"),),
        push=(("VEC4", "color"),),
    ),
    "reflect_points_color": _reflect_points("color"),
    "reflect_points_position": _reflect_points("position"),
    # The forward phase's solver on explicit (camera, point) pairs, a pixel per pair and root slot.
    "probe_projection": ShaderSpec(
        "probe_projection.vert.glsl",
        "probe_projection.frag.glsl",
        vertex_in=(("INT", "pair"),),
        push=(
            ("INT", "root"),
            ("INT", "cams_shift"),
            ("INT", "points_shift"),
            ("INT", "out_shift"),
            ("IVEC2", "out_size"),
        ),  # fmt: skip
        samplers=("cams_tex", "points_tex"),
        flat=(("VEC4", "v_out"),),
        vertex_lib=SOLVER,
        contract=True,
    ),
    "reflector_composite": ShaderSpec(
        "reflector_composite.vert.glsl",
        "reflector_composite.frag.glsl",
        vertex_in=(("VEC3", "pos"), ("VEC3", "nrm")),
        # viewproj, model: the batch to clip and to world (its rigid motion since it was built); the
        # rest in the block (blocks.C3RC_SURFACE). The output, the world image (env_tex) and the
        # view table (view_lut_tex) are its variants' switches (composite_name).
        push=(("MAT4", "viewproj"), ("MAT4", "model")),
        block=(C3RC_SURFACE, "surface"),
        # shadow_tex, shadow_tab: the frame's shadow atlas, for a non-metallic layer and a rough mirror
        samplers=("reflection_tex", "env_tex", "lights_tex", "view_lut_tex", "shadow_tex", "shadow_tab"),
        smooth=(("VEC3", "v_world"), ("VEC3", "v_normal")),
        fragment_lib=(
            "c3rc_lamps.glsl",
            "c3rc_light_terms.glsl",
            "c3rc_environment.glsl",
            "c3rc_valid.glsl",
            "c3rc_display.glsl",
        ),
        view_lut=True,
        # its C3RC_* switches' defines: below, _composite_variants
    ),
    # The headless backdrop: a diffuse mesh's corners (core/backdrop.py) shaded as the points are.
    "backdrop": ShaderSpec(
        "backdrop.vert.glsl",
        "backdrop.frag.glsl",
        # the corners' colours; a textured variant's read uv instead (backdrop_name)
        vertex_in=(("VEC3", "pos"), ("VEC3", "nrm"), ("VEC4", "col")),
        # viewproj: the batch to clip, as depth_only's; model_*: its rows into the frame's relative
        # coordinates; gloss, emission: its material's specular layer and emitted radiance (as the
        # points'). 144 bytes: past a device's push-constant space Blender's Vulkan backend puts them
        # in a uniform buffer. The rest in the forward phase's frame block.
        push=(
            ("MAT4", "viewproj"),
            ("VEC4", "model_x"),
            ("VEC4", "model_y"),
            ("VEC4", "model_z"),
            ("VEC4", "gloss"),
            ("VEC4", "emission"),
        ),
        frame_block=True,
        samplers=("lights_tex", "shadow_tex", "shadow_tab", "brdf_tex", "view_lut_tex"),
        smooth=(("VEC3", "v_pos"), ("VEC3", "v_normal"), ("VEC4", "v_color"), ("VEC2", "v_uv")),
        fragment_lib=("c3rc_lamps.glsl", "c3rc_light_terms.glsl", "c3rc_shading.glsl", "c3rc_display.glsl"),
        view_lut=True,
        # C3RC_OUTPUT and C3RC_TEXTURED: below, backdrop_name
    ),
    # ... and the world's image behind it (inv_viewproj: clip to world); C3RC_OUTPUT: backdrop_name.
    "backdrop_world": ShaderSpec(
        "backdrop_world.vert.glsl",
        "backdrop_world.frag.glsl",
        vertex_in=(("VEC2", "pos"),),
        push=(("MAT4", "inv_viewproj"),),
        samplers=("env_tex", "view_lut_tex", "lights_tex"),  # lights_tex: the library's highlights'
        smooth=(("VEC2", "v_ndc"),),
        fragment_lib=("c3rc_environment.glsl", "c3rc_display.glsl"),
        view_lut=True,
    ),
    # A tile of the shadow atlas: each occluder's distance to a lamp, or depth along a sun's light
    # (lamp.w 1 or 0; core/shadows.py).
    "shadow_depth": ShaderSpec(
        "shadow_depth.vert.glsl",
        "shadow_depth.frag.glsl",
        vertex_in=(("VEC3", "pos"),),
        # viewproj: the occluder's coordinates to the tile; model_*: their rows to world (128 bytes)
        push=(
            ("MAT4", "viewproj"),
            ("VEC4", "lamp"),
            ("VEC4", "model_x"),
            ("VEC4", "model_y"),
            ("VEC4", "model_z"),
        ),
        smooth=(("VEC3", "v_world"),),
    ),
    # The reflectors' nearest surface for the compute path's second hits (three targets).
    "mirror_gbuffer": ShaderSpec(
        "mirror_gbuffer.vert.glsl",
        "mirror_gbuffer.frag.glsl",
        # elev: the triangle's bound from mirror_horizon (1: its second hits are always traced);
        # sided: 1 for a two-sided mirror
        vertex_in=(("VEC3", "pos"), ("VEC3", "nrm"), ("FLOAT", "elev"), ("FLOAT", "sided")),
        # viewproj: the batch's coordinates to clip; model: to the frame's relative ones (a rigid move)
        push=(("MAT4", "viewproj"), ("MAT4", "model")),
        smooth=(("VEC3", "v_pos"), ("VEC3", "v_normal")),
        flat=(("FLOAT", "v_elev"), ("FLOAT", "v_sided")),
        outputs=("out_position", "out_normal", "out_face"),
    ),
    "depth_only": ShaderSpec(
        "depth_only.vert.glsl",
        "depth_only.frag.glsl",
        vertex_in=(("VEC3", "pos"),),
        push=(("MAT4", "viewproj"), ("VEC4", "color")),
    ),
    # The compute forward phase (gpu/compute_forward.py): projections, splats, their weighted sums,
    # the resolve.
    # The backward phase's per-camera bounds and hull planes (gpu/cull.py), then its kd-tree
    # traversal, one level a dispatch.
    "cull_setup": ShaderSpec(
        "cull_setup.comp.glsl",
        push=(
            ("INT", "n_cams"),
            ("INT", "use_lod"),
            ("INT", "use_slabs"),
            ("VEC4", "root_box_lo"),
            ("VEC4", "root_box_hi"),
        ),  # fmt: skip
        samplers=("cams_in",),
        culling=True,
        images=(
            ("RGBA32F", "FLOAT_2D", "cam_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "planes_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "first_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "lod_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "slab_img", "WRITE"),
            ("R32UI", "UINT_2D_ATOMIC", "counters", "RW"),
        ),  # fmt: skip
        vertex_lib=("cull_common.glsl", "cull_lod_bounds.glsl"),
        local_size=(64, 1, 1),
    ),
    "cull_level": ShaderSpec(
        "cull_level.comp.glsl",
        push=(
            ("INT", "n_pairs"),
            ("INT", "next_base"),
            ("INT", "out_capacity"),
            ("INT", "use_lod"),
            ("INT", "use_facing"),
            ("FLOAT", "lod_px"),
        ),  # fmt: skip
        samplers=("cam_tex", "planes_tex", "lod_tex", "node_tex", "cone_tex", "slab_tex"),
        images=(
            ("RGBA32F", "FLOAT_2D", "pairs_img", "READ"),
            ("RGBA32F", "FLOAT_2D", "next_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "leaf_img", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "rep_img", "WRITE"),
            ("R32UI", "UINT_2D_ATOMIC", "counters", "RW"),
        ),  # fmt: skip
        culling=True,
        vertex_lib=("cull_common.glsl",),
        local_size=(64, 1, 1),
    ),
    "forward_probe": ShaderSpec(
        "forward_probe.comp.glsl",
        push=(
            ("MAT4", "model"),
            ("INT", "pair_count"),
            ("FLOAT", "spacing"),
        ),  # fmt: skip
        samplers=("points_tex", "normals_tex", "cams_tex", "pairs_tex"),
        images=(("RGBA32F", "FLOAT_2D", "counts_img", "WRITE"),),
        vertex_lib=(*SOLVER, "c3rc_footprint.glsl"),
        frame_block=True,
        contract=True,
        defines=(("MIN_KEPT", f"{MIN_KEPT}.0"),),
        local_size=(64, 1, 1),
    ),
    "forward_project": ShaderSpec(
        "forward_project.comp.glsl",
        push=(
            ("MAT4", "model"),
            ("INT", "total"),
            ("INT", "pair_count"),
            ("INT", "record_capacity"),
            ("INT", "record_shift"),
            ("FLOAT", "spacing"),
            ("INT", "mirror"),
            ("INT", "mirror_of"),
        ),  # fmt: skip
        samplers=("points_tex", "normals_tex", "cams_tex", "pairs_tex", "prefix_tex"),
        images=(
            *_projections("WRITE"),
            ("R32UI", "UINT_2D_ATOMIC", "proj_counter", "RW"),
        ),  # fmt: skip
        vertex_lib=(*SOLVER, "c3rc_footprint.glsl"),
        frame_block=True,
        contract=True,
        defines=(("MIN_KEPT", f"{MIN_KEPT}.0"), ("POINTS_PER_INVOCATION", str(POINTS_PER_INVOCATION))),
        local_size=(64, 1, 1),
    ),
    "forward_splats": ShaderSpec(
        "forward_splats.comp.glsl",
        push=(
            ("MAT4", "model"),
            ("INT", "total"),
            ("INT", "record_capacity"),
            ("INT", "record_shift"),
            ("FLOAT", "spacing"),
            ("INT", "mirror"),
            ("VEC4", "gloss"),
            ("VEC4", "emission"),  # the source's emitted radiance (Source.emission), w 0
        ),  # fmt: skip
        samplers=(
            "points_tex",
            "colors_tex",
            "normals_tex",
            "cams_tex",
            "lights_tex",
            "env_tex",
            "shadow_tex",
            "shadow_tab",
            "brdf_tex",
            "gbuf_position",
            "gbuf_face",
        ),
        images=(
            ("R32UI", "UINT_2D_ATOMIC", "depth_img", "RW"),
            *_records("WRITE"),
            ("R32UI", "UINT_2D_ATOMIC", "counter_img", "RW"),
            *_projections("READ"),
        ),  # fmt: skip
        vertex_lib=(*FORWARD_LIB, "c3rc_footprint.glsl", "c3rc_spans.glsl"),
        frame_block=True,
        contract=True,
        defines=(("MIN_KEPT", f"{MIN_KEPT}.0"),),  # c3rc_footprint.glsl's
        local_size=(64, 1, 1),
    ),
    # The construction's fold and level-of-detail bounds for cameras it did not make (refined pieces).
    "c3rc_camera_bounds": ShaderSpec(
        "c3rc_camera_bounds.comp.glsl",
        push=(("MAT4", "view_proj"), ("VEC4", "screen"), ("INT", "n_cams")),
        samplers=("cams_tex",),
        images=(("RGBA32F", "FLOAT_2D", "bounds_img", "WRITE"),),
        vertex_lib=("c3rc_fold.glsl",),
        defines=(("TRI_SHIFT", str(CONSTRUCT_TRI_SHIFT)),),
        local_size=(64, 1, 1),
    ),
    # A reflector's screen area and its share in too-small triangles (gpu/construct.py).
    "c3rc_screen_share": ShaderSpec(
        "c3rc_screen_share.comp.glsl",
        push=(("MAT4", "view_proj"), ("VEC4", "screen"), ("INT", "n_tris")),
        samplers=("tris_tex",),
        images=(("RGBA32F", "FLOAT_2D", "share_img", "WRITE"),),
        vertex_lib=("c3rc_tris.glsl",),
        defines=(("TRI_SHIFT", str(CONSTRUCT_TRI_SHIFT)),),
        local_size=(64, 1, 1),
    ),
    # How high above its plane each reflector triangle sees a mirror (gpu/horizon.py), once a geometry.
    "mirror_horizon": ShaderSpec(
        "mirror_horizon.comp.glsl",
        # Not an INT first: on OpenGL that one read a sampler's unit (n_tris came as 2; bpy 5.3.1).
        push=(("FLOAT", "t_min"), ("INT", "leaf_size"), ("INT", "n_leaves"), ("INT", "n_tris")),
        samplers=("tris_tex", "bvh_nodes", "bvh_slots"),
        images=(("RGBA32F", "FLOAT_2D", "bound_img", "WRITE"),),
        vertex_lib=("mirror_bvh.glsl",),
        defines=(("MIRROR_BVH_SHIFT", str(MIRROR_BVH_SHIFT)), ("TRI_SHIFT", str(CONSTRUCT_TRI_SHIFT))),
        local_size=(64, 1, 1),
    ),
    # The mirror's second hits, in dispatches of one file: the pixels to trace, the traces, the hits; and
    # the clearing of the last frame's hits.
    "forward_self_select": ShaderSpec(
        "forward_self.comp.glsl",
        push=(
            ("MAT4", "inv_viewproj"),
            ("INT", "rect_x"),
            ("INT", "rect_y"),
            ("INT", "rect_w"),
            ("INT", "rect_h"),
        ),  # fmt: skip
        samplers=("gbuf_position", "gbuf_normal", "gbuf_face"),
        images=(
            ("R32UI", "UINT_2D_ATOMIC", "counter_img", "RW"),
            ("RGBA32F", "FLOAT_2D", "self_list", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "self_ray", "WRITE"),
        ),  # fmt: skip
        vertex_lib=("c3rc_valid.glsl",),
        frame_block=True,
        defines=(("SELF_SELECT", "1"), ("SELF_LIST_SHIFT", str(SELF_LIST_SHIFT))),
        local_size=(8, 8, 1),
    ),
    "forward_self": ShaderSpec(
        "forward_self.comp.glsl",
        push=(
            ("MAT4", "to_bvh"),
            ("INT", "leaf_size"),
            ("INT", "n_leaves"),
            ("INT", "total"),
            ("FLOAT", "t_min"),
        ),  # fmt: skip
        samplers=("bvh_nodes", "bvh_slots", "self_list", "self_ray"),
        images=(
            ("R32UI", "UINT_2D_ATOMIC", "counter_img", "RW"),
            ("RGBA32F", "FLOAT_2D", "self_hit", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "self_hit_uv", "WRITE"),
        ),  # fmt: skip
        vertex_lib=("mirror_bvh.glsl",),
        defines=(
            ("SELF_TRACE", "1"),
            ("MIRROR_BVH_SHIFT", str(MIRROR_BVH_SHIFT)),
            ("SELF_LIST_SHIFT", str(SELF_LIST_SHIFT)),
        ),
        local_size=(64, 1, 1),
    ),
    "forward_self_clear": ShaderSpec(
        "forward_self.comp.glsl",
        push=(("INT", "total"),),
        samplers=("self_list", "self_ray", "self_hit"),
        images=(("RGBA32F", "FLOAT_2D", "self_color", "WRITE"), ("RGBA32F", "FLOAT_2D", "self_pos", "WRITE")),
        defines=(("SELF_CLEAR", "1"), ("SELF_LIST_SHIFT", str(SELF_LIST_SHIFT))),
        local_size=(64, 1, 1),
    ),
    "forward_self_shade": ShaderSpec(
        "forward_self.comp.glsl",
        push=(
            ("MAT4", "to_bvh"),
            ("INT", "record_capacity"),
            ("INT", "record_shift"),
            ("INT", "leaf_size"),
            ("INT", "n_leaves"),
            ("INT", "glossy_bounces"),
            ("INT", "total"),
            ("FLOAT", "t_min"),
        ),  # fmt: skip
        samplers=(
            "bvh_nodes",
            "bvh_slots",
            "lights_tex",
            "env_tex",
            "self_list",  # samplers: the eight image units are taken
            "self_ray",
            "self_hit",
            "self_hit_uv",
        ),
        images=(
            ("R32UI", "UINT_2D_ATOMIC", "depth_img", "RW"),
            *_records("WRITE"),
            ("R32UI", "UINT_2D_ATOMIC", "counter_img", "RW"),
            ("RGBA32F", "FLOAT_2D", "self_color", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "self_pos", "WRITE"),
        ),  # fmt: skip
        vertex_lib=("c3rc_lamps.glsl", "c3rc_environment.glsl", "mirror_bvh.glsl", "c3rc_valid.glsl"),
        frame_block=True,
        defines=(("MIRROR_BVH_SHIFT", str(MIRROR_BVH_SHIFT)), ("SELF_LIST_SHIFT", str(SELF_LIST_SHIFT))),
        local_size=(64, 1, 1),
    ),
    "forward_accumulate": ShaderSpec(
        "forward_accumulate.comp.glsl",
        # acc_cols: the sums' layout, 8 channels a pixel in an acc_cols x (8 / acc_cols) block;
        # positions 0: the frame's positions are not read (channels 4-7 stay empty)
        push=(
            ("INT", "total"),
            ("INT", "record_shift"),
            ("INT", "acc_x"),
            ("INT", "acc_y"),
            ("INT", "acc_w"),
            ("INT", "acc_h"),
            ("INT", "acc_cols"),
            ("INT", "positions"),
        ),
        images=(
            *_records("READ"),
            ("R32UI", "UINT_2D", "depth_img", "READ"),
            ("R32UI", "UINT_2D_ATOMIC", "accum_img", "RW"),
            ("R32UI", "UINT_2D", "counter_img", "READ"),
        ),
        vertex_lib=("c3rc_spans.glsl",),
        defines=(("LANES_LOG2", str(ACCUMULATE_LANES.bit_length() - 1)),),
        local_size=(64, 1, 1),
    ),
    "forward_resolve": ShaderSpec(
        "forward_resolve.comp.glsl",
        # rect: the reflectors' screen rectangle, the only pixels the composite reads; acc: the
        # window the sums hold (compute_forward.sums_window)
        push=(
            ("INT", "width"),
            ("INT", "height"),
            ("INT", "rect_x"),
            ("INT", "rect_y"),
            ("INT", "rect_w"),
            ("INT", "rect_h"),
            ("INT", "acc_x"),
            ("INT", "acc_y"),
            ("INT", "acc_cols"),
            ("INT", "positions"),
        ),
        images=(
            ("R32UI", "UINT_2D", "accum_img", "READ"),
            ("RGBA32F", "FLOAT_2D", "color_out", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "position_out", "WRITE"),
            ("RGBA32F", "FLOAT_2D", "self_color", "READ"),
            ("RGBA32F", "FLOAT_2D", "self_pos", "READ"),
        ),  # fmt: skip
        local_size=(8, 8, 1),
    ),
    # The debug views: world-space positions with a colour per vertex, for LINES and TRIS.
    "debug_color": ShaderSpec(
        "debug_color.vert.glsl",
        "debug_color.frag.glsl",
        vertex_in=(("VEC3", "pos"), ("VEC4", "color")),
        push=(("MAT4", "viewproj"), ("FLOAT", "depth_bias")),
        smooth=(("VEC4", "v_color"),),
    ),
}

# The composite's variants (reflector_composite.frag.glsl's C3RC_* switches), each compiled when a
# frame first needs it; "reflector_composite" itself: sRGB over a uniform world, a metal, no filling.
COMPOSITE_OUTPUTS = ("linear", "srgb", "view")  # C3RC_OUTPUT 0, 1, 2 (the scene's view table)
# composite_name's switches, in its argument order, and the macro each sets
COMPOSITE_SWITCHES = (
    ("env_image", "C3RC_ENV_IMAGE"),
    ("dielectric", "C3RC_DIELECTRIC"),
    ("hole_fill", "C3RC_HOLE_FILL"),
    ("rough", "C3RC_ROUGH"),
)


def composite_name(
    output: str = "srgb",
    env_image: bool = False,
    dielectric: bool = False,
    hole_fill: bool = False,
    rough: bool = False,
) -> str:
    """The SPECS name of the composite compiled for ``output`` (one of COMPOSITE_OUTPUTS), a world
    image (else a uniform colour), a non-metallic layer, the vertex path's gap filling, and a rough
    mirror's lamp lobes."""
    if output not in COMPOSITE_OUTPUTS:
        raise ValueError(f"composite output {output!r} is not one of {COMPOSITE_OUTPUTS}")
    on = (env_image, dielectric, hole_fill, rough)
    flags = [name for (name, _), flag in zip(COMPOSITE_SWITCHES, on, strict=True) if flag]
    if output == "srgb" and not flags:
        return "reflector_composite"
    return "_".join(["reflector_composite", output, *flags])  # a GLSL identifier: it names the interface


def _composite_variants(base: ShaderSpec) -> dict[str, ShaderSpec]:
    variants = {}
    for output, *on in product(COMPOSITE_OUTPUTS, *[(False, True)] * len(COMPOSITE_SWITCHES)):
        switches = {"C3RC_OUTPUT": str(COMPOSITE_OUTPUTS.index(output))}
        switches.update(
            (macro, str(int(flag))) for (_, macro), flag in zip(COMPOSITE_SWITCHES, on, strict=True)
        )
        variants[composite_name(output, *on)] = replace(base, defines=tuple(switches.items()))
    return variants


SPECS.update(_composite_variants(SPECS["reflector_composite"]))


# Clip-space depth bias that lets a surface pass the depth test against its own depth, drawn first:
# the composite's reflectors (through its block), the backdrop's meshes (each pixel shaded once).
DEPTH_BIAS = 2e-5


def backdrop_name(output: str = "srgb", textured: bool = False, world: bool = False) -> str:
    """The SPECS name of the backdrop compiled for ``output`` (one of COMPOSITE_OUTPUTS) and an image
    texture on the base colour (its sampler, base_tex, is declared only then); with ``world``, of its
    world image's pass."""
    if output not in COMPOSITE_OUTPUTS:
        raise ValueError(f"backdrop output {output!r} is not one of {COMPOSITE_OUTPUTS}")
    if world:
        return f"backdrop_world_{output}"
    return f"backdrop_{output}" + ("_textured" if textured else "")


def _backdrop_variants(base: ShaderSpec) -> dict[str, ShaderSpec]:
    variants = {}
    for output, textured in product(COMPOSITE_OUTPUTS, (False, True)):
        defines = (
            ("C3RC_OUTPUT", str(COMPOSITE_OUTPUTS.index(output))),
            ("C3RC_TEXTURED", str(int(textured))),
            ("C3RC_DEPTH_BIAS", repr(DEPTH_BIAS)),
        )
        samplers = (*base.samplers, "base_tex") if textured else base.samplers
        corners = (*base.vertex_in[:2], ("VEC2", "uv")) if textured else base.vertex_in
        variants[backdrop_name(output, textured)] = replace(
            base, defines=defines, samplers=samplers, vertex_in=corners
        )
    return variants


SPECS.update(_backdrop_variants(SPECS.pop("backdrop")))
SPECS.update(
    {
        backdrop_name(output, world=True): replace(
            SPECS["backdrop_world"], defines=(("C3RC_OUTPUT", str(COMPOSITE_OUTPUTS.index(output))),)
        )
        for output in COMPOSITE_OUTPUTS
    }
)
del SPECS["backdrop_world"]


def get(name: str) -> object:
    """The compiled ``gpu.types.GPUShader`` called ``name``, built once per process."""
    shader = _cache.get(name)
    if shader is None:
        if name not in SPECS:
            raise KeyError(f"unknown shader {name!r}; known: {sorted(SPECS)}")
        import gpu

        shader = gpu.shader.create_from_info(SPECS[name].create_info(name))
        _cache[name] = shader
    return shader


def clear_cache() -> None:
    """Forget compiled shaders (on unregister, so a reloaded add-on compiles its new sources)."""
    _cache.clear()
