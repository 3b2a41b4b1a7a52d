// How much of a reflector's screen area lies in triangles too small to hold a camera
// (addon/core/reflector_lod.py's screen_areas and needs_coarsening, in float32): one invocation sums
// CHUNK consecutive triangles of the construction's mesh table (c3rc_construct.comp.glsl's tris_tex),
// so the CPU adds a few thousand partial sums, not an area per triangle.
// Out: share_img, a texel per invocation: (screen area, of it in triangles under min_px, 0, 0), px^2.
#define CHUNK 64

void main()
{
  int g = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int first = g * CHUNK;
  if (first >= n_tris) {
    return;
  }
  float total = 0.0, small = 0.0;
  for (int i = first; i < min(first + CHUNK, n_tris); i++) {
    vec2 s[3];
    bool front = true;
    for (int k = 0; k < 3; k++) {
      vec4 c = view_proj * vec4(tri_texel(i, k).xyz, 1.0);
      front = front && c.w > 0.0;
      s[k] = c.xy / (c.w > 0.0 ? c.w : 1.0) * (0.5 * screen.xy);
    }
    vec2 a = s[1] - s[0], b = s[2] - s[0];
    float area = front ? 0.5 * abs(a.x * b.y - a.y * b.x) : 0.0;
    total += area;
    small += area < screen.z ? area : 0.0;
  }
  imageStore(share_img, ivec2(g & ((1 << TRI_SHIFT) - 1), g >> TRI_SHIFT), vec4(total, small, 0.0, 0.0));
}
