"""Uniform blocks declared once: the member list gives both the GLSL struct and the std140 packing.

Members are ``float``, ``int``, ``vec4``, ``ivec4`` or ``mat4`` (no ``vec3``, whose std140 alignment
differs between backends); scalars are grouped four to a 16-byte row, and the block pads itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_SIZES = {"float": 1, "int": 1, "vec4": 4, "ivec4": 4, "mat4": 16}  # in 4-byte words


@dataclass(frozen=True)
class UniformBlock:
    """A std140 struct: ``members`` is [(glsl type, name, comment)], in order."""

    name: str
    members: tuple[tuple[str, str, str], ...]

    def offsets(self) -> dict[str, int]:
        """Word offset of each member; raises if a vector would straddle a 16-byte row."""
        out, at = {}, 0
        for kind, name, _ in self.members:
            n = _SIZES[kind]
            if n > 1 and at % 4:
                raise ValueError(
                    f"{self.name}.{name}: a {kind} must start a 16-byte row; group scalars in fours"
                )
            out[name] = at
            at += n
        return out

    @property
    def words(self) -> int:
        last_kind, last = self.members[-1][0], self.offsets()[self.members[-1][1]]
        return -(-(last + _SIZES[last_kind]) // 4) * 4  # rounded up to a whole row

    def glsl(self) -> str:
        """The struct for ``GPUShaderCreateInfo.typedef_source``."""
        lines = [f"struct {self.name} {{"]
        for kind, name, comment in self.members:
            lines.append(f"  {kind} {name};" + (f"  // {comment}" if comment else ""))
        pad = self.words - sum(_SIZES[k] for k, _, _ in self.members)
        lines += [f"  float _pad{i};" for i in range(pad)]
        return "\n".join([*lines, "};", ""])

    def pack(self, **values: object) -> np.ndarray:
        """float32 words of the block; ints are stored bit-exact, matrices column-major (GLSL's)."""
        offsets = self.offsets()
        unknown = set(values) - set(offsets)
        if unknown:
            raise KeyError(f"{self.name} has no member {sorted(unknown)}")
        buf = np.zeros(self.words, np.float32)
        ints = buf.view(np.int32)
        for kind, name, _ in self.members:
            if name not in values:
                continue
            at, n = offsets[name], _SIZES[kind]
            v = np.asarray(values[name])
            if kind == "mat4":
                buf[at : at + n] = np.asarray(v, np.float32).reshape(4, 4).T.ravel()
            elif kind in ("int", "ivec4"):
                ints[at : at + n] = np.asarray(v, np.int32).ravel()
            else:
                buf[at : at + n] = np.asarray(v, np.float32).ravel()
        return buf


# The forward phase's per-frame constants (the source's matrix and the root count per pair are
# push constants: they change between draws of one frame).
C3RC_FRAME = UniformBlock(
    "C3RCFrame",
    (
        ("mat4", "viewproj", "world to clip"),
        ("vec4", "eye", "world eye, w = 1"),
        ("vec4", "light_dir", "unit direction towards the sun, w = 0"),
        ("vec4", "light_color", "sun's diffuse factor (strength / pi x colour), a = 1"),
        ("vec4", "sh0", "the world light on the points: E(n) / pi in 9 SH terms (core.irradiance)"),
        ("vec4", "sh1", ""),
        ("vec4", "sh2", ""),
        ("vec4", "sh3", ""),
        ("vec4", "sh4", ""),
        ("vec4", "sh5", ""),
        ("vec4", "sh6", ""),
        ("vec4", "sh7", ""),
        ("vec4", "sh8", ""),
        ("vec4", "env_color", "the world colour; w > 0.5: env_tex holds the world image (self-reflection)"),
        ("float", "splat_px", "point size in pixels"),
        ("float", "depth_scale", "push-back depth per world unit (1 / scene diagonal)"),
        ("int", "points_shift", "the tables are 2^shift texels wide"),
        ("int", "cams_shift", ""),
        ("int", "pairs_shift", ""),
        ("int", "shade", "1: Lambert under the sun plus the ambient; 0: the points' own colours"),
        ("int", "cull_backfacing", "1: drop points whose normal faces away from the mirror"),
        ("int", "width", "viewport in pixels"),
        ("int", "height", ""),
        ("float", "r_min_px", "compute path: splat radius clamp, pixels"),
        ("float", "r_max_px", ""),
        ("float", "footprint_k", "compute path: splat radius in sample spacings"),
        ("float", "pos_scale", "compute path: world offset to [-0.5, 0.5] for the position sums"),
        ("float", "lod_px", "level of detail: a representative lands within this many pixels of its points"),
        ("int", "n_lights", "rows of lights_tex (core.lights.pack_lights)"),
        ("int", "shadow_tiles", "tiles in the shadow atlas shadow_tex (core.shadows); 0: no shadows"),
        ("int", "hidden_test", "1: a point shows only where its base is the reflectors' nearest surface"),
        (
            "float",
            "thin_px2",
            "compute path: a leaf's samples are thinned to this screen area each (px^2); 0: off",
        ),
    ),
)

# The composite's per-reflector constants (reflector_composite): a uniform block, since its two
# matrices (the batch to clip and to world, which carry a rigid move) fill the 128 bytes of push
# constants that every GPU offers.
C3RC_SURFACE = UniformBlock(
    "C3RCSurface",
    (
        ("vec4", "tint", "the base colour, w its metallic"),
        ("vec4", "env_color", "the world colour"),
        ("vec4", "eye", "world eye, w the IOR of a non-metallic layer"),
        ("vec4", "params", "x hole-fill radius, y roughness, z lamps in lights_tex, w depth bias"),
        # What lights a non-metallic layer and a rough mirror's lamps, as the forward phase lights its
        # points (c3rc_light_terms.glsl).
        ("vec4", "origin", "the frame's origin (the shadow atlas is relative to it), w the atlas' tiles"),
        ("vec4", "sh0", "the world light on the layer: E(n) / pi in 9 SH terms (core.irradiance)"),
        *(("vec4", f"sh{k}", "") for k in range(1, 9)),
    ),
)
