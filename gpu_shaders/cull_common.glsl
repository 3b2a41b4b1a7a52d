// What the GPU culling's shaders share (cull_setup.comp.glsl, cull_level.comp.glsl and the libraries).
// Defined by gpu_shaders (from gpu/cull.py and core/lod.py, one source for both sides): SHIFT (every
// table and list is 2^SHIFT texels a row), CAM_IN, CAM_TEXELS, MAX_PLANES, LOD_TEXELS, BINS, and the
// reference's REL_EDGE, REL_EXTENT, BASE_SLACK. The kd-tree's root box comes as vec4 push constants
// (no vec3 padding rules).

#define REL32 4.0e-6  // relative slack of a float32 comparison of a few products and sums
#define root_lo (root_box_lo.xyz)
#define root_hi (root_box_hi.xyz)

ivec2 xy_of(int index)
{
  return ivec2(index & ((1 << SHIFT) - 1), index >> SHIFT);
}

