// The first fold and the pixels per barycentric unit of given cameras (c3rc_fold.glsl: never after
// core/sweeping.py's first_fold, never below core/lod.py's pixels_per_bary), as the construction
// computes them for its own: for the pieces refinement makes (core/refine.py), which it never saw. In
// numpy those two analyses cost about 1.3 ms of overhead a frame for a few dozen pieces.
//
// In:  cams_tex, 6 texels a camera, 2^10 cameras a row: its corners relative to the origin view_proj is
//      for, then its unit construction rays; screen = (width, height, 0, 0).
// Out: bounds_img, a texel a camera: (first fold, -1 for none; pixels per barycentric unit; 0; 0).

vec3 cam_texel(int i, int k)
{
  return texelFetch(cams_tex, ivec2((i & ((1 << TRI_SHIFT) - 1)) * 6 + k, i >> TRI_SHIFT), 0).xyz;
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= n_cams) {
    return;
  }
  vec3 p[3] = vec3[3](cam_texel(i, 0), cam_texel(i, 1), cam_texel(i, 2));
  vec3 d[3] = vec3[3](cam_texel(i, 3), cam_texel(i, 4), cam_texel(i, 5));
  float L = max(max(length(p[0] - p[2]), length(p[1] - p[0])), length(p[2] - p[1]));
  float rel_e = corner_rounding(p);
  imageStore(bounds_img, ivec2(i & ((1 << TRI_SHIFT) - 1), i >> TRI_SHIFT),
             vec4(first_fold(p, d, L, rel_e), pixels_per_bary(p, rel_e), 0.0, 0.0));
}
