// What the GPU culling's shaders share (cull_setup.comp.glsl and its libraries): every table and list
// is 2^SHIFT texels a row; the kd-tree's root box comes as vec4 push constants (no vec3 padding rules).

#define SHIFT 12
#define root_lo (root_box_lo.xyz)
#define root_hi (root_box_hi.xyz)

ivec2 xy_of(int index)
{
  return ivec2(index & ((1 << SHIFT) - 1), index >> SHIFT);
}

