// Probe of the forward phase's solver: vertex `pair` projects point `pair` through camera `pair`
// (c3rc_project, exactly what reflect_points runs) and writes root slot `root` as one pixel,
// (t, a, b, c), or zeros where that slot holds no valid projection. Tests and the stability
// suite read it back to score what the GPU computes, not only the numpy reference.
void main()
{
  bool planar;
  C3RC cam = c3rc_load(cams_tex, pair, cams_shift, planar);
  vec3 P = fetch(points_tex, pair, points_shift).xyz;
  float t;
  vec3 abc;
  bool ok = c3rc_project(cam, P, root, t, abc);
  v_out = ok ? vec4(t, abc) : vec4(0.0);
  int width = 1 << out_shift;
  vec2 px = vec2(float(pair & (width - 1)), float(pair >> out_shift)) + 0.5;
  gl_Position = vec4(px / vec2(out_size) * 2.0 - 1.0, 0.0, 1.0);
  gl_PointSize = 1.0;
}
