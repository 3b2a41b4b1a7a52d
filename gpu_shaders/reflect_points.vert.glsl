// Forward phase (paper sec. 6): one vertex per (candidate pair, point slot, root slot).
// Instance i draws pair i / roots_per_pair, root i % roots_per_pair; the vertex attribute `slot`
// is the point's place inside the pair's kd-tree leaf. Invalid roots and empty slots are clipped.

void clip_away()
{
  gl_Position = vec4(2.0, 2.0, 2.0, 1.0);  // outside the clip volume: the point is discarded
  gl_PointSize = 1.0;
  v_color = vec4(0.0);
  v_world = vec3(0.0);
}

void main()
{
  int pair = gpu_InstanceIndex, root = 0;
  if (roots == 3) {  // three root slots a pair: divide by 3 as a float (exact below 2^22)
    pair = int(floor((float(gpu_InstanceIndex) + 0.5) / 3.0));
    root = gpu_InstanceIndex - 3 * pair;
  }
  vec4 pr = fetch(pairs_tex, pair, frame.pairs_shift);
  if (slot >= int(pr.z)) {
    clip_away();
    return;
  }
  int point = int(pr.y) + slot;
  bool planar;
  C3RC cam = c3rc_load(cams_tex, int(pr.x), frame.cams_shift, planar);
  vec3 P = (model * vec4(fetch(points_tex, point, frame.points_shift).xyz, 1.0)).xyz;
  vec3 n = mat3(model) * fetch(normals_tex, point, frame.points_shift).xyz;
  // The point faces away from the mirror: the surface in front of it hides it in the reflection, and
  // culling it keeps it from showing through sampling gaps of that surface (a two-sided mirror's own
  // points show either side). Facing away from the whole base, it needs no solve.
  bool one_sided = mirror == 0 ? frame.cull_backfacing == 1 : mirror == 1;
  if (one_sided && c3rc_faces_away(cam, P, n, C3RC_BARY_TOL)) {
    clip_away();
    return;
  }

  vec3 abc;
  if (planar) {
    if (root > 0 || !c3rc_planar_project(cam, P, frame.eye.xyz, abc)) {
      clip_away();
      return;
    }
  }
  else {
    float t;
    if (!c3rc_project(cam, P, root, t, abc)) {
      clip_away();
      return;
    }
  }
  vec3 B = abc.x * cam.v1 + abc.y * cam.v2 + abc.z * cam.v3;  // where the point shows on the reflector
  if ((one_sided && dot(n, P - B) > 0.0) ||
      (mirror != 0 && c3rc_reflector_of(cams_tex, int(pr.x), frame.cams_shift) == mirror_of &&
       distance(P, B) < c3rc_self_gap(cam.v1, cam.v2, cam.v3, spacing)))
  {
    clip_away();
    return;
  }
  gl_Position = frame.viewproj * vec4(B, 1.0);
  vec2 xy = (gl_Position.xy / gl_Position.w * 0.5 + 0.5) * vec2(frame.width, frame.height);
  if (frame.hidden_test == 1 && !base_visible(B, xy)) {  // a nearer reflector hides B there
    clip_away();
    return;
  }
  // Push-back (paper sec. 6): depth is the distance from the point to the reflector, so the reflected
  // point nearest the reflector wins wherever two land on one pixel.
  float depth = clamp(distance(P, B) * frame.depth_scale, 0.0, 1.0);
  gl_Position.z = (2.0 * depth - 1.0) * gl_Position.w;
  gl_PointSize = frame.splat_px;
  vec4 albedo = fetch(colors_tex, point, frame.points_shift);
  // A reflector's own point (self-reflection) shows what it reflects of the ray that reached it; its
  // alpha marks it (2, where a diffuse point has 1).
  v_color = mirror == 0 ? vec4(c3rc_shade(albedo.rgb, n, P, normalize(B - P), gloss) + emission.rgb, 1.0)
                        : vec4(c3rc_mirror_point(albedo.rgb, n, normalize(P - B), P, frame.env_color, frame.n_lights), 2.0);
  v_world = P;
}
