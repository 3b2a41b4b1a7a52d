// Forward phase (paper sec. 6): one vertex per (candidate pair, point slot, root slot).
// Instance i draws pair i / roots_per_pair, root i % roots_per_pair; the vertex attribute `slot`
// is the point's place inside the pair's kd-tree leaf. Invalid roots and empty slots are clipped.

vec4 fetch(sampler2D tex, int index, int width)
{
  return texelFetch(tex, ivec2(index % width, index / width), 0);
}

void clip_away()
{
  gl_Position = vec4(2.0, 2.0, 2.0, 1.0);  // outside the clip volume: the point is discarded
  gl_PointSize = 1.0;
  v_color = vec4(0.0);
  v_world = vec3(0.0);
}

// Planar mirror: the exact pinhole at the mirrored eye (closed form, no cubic).
int planar_project(C3RC cam, vec3 P, float bary_tol, out vec3 abc)
{
  vec3 n = cross(cam.v2 - cam.v1, cam.v3 - cam.v1);
  float ln = length(n);
  n /= ln;
  vec3 eye = frame.eye.xyz;
  float he = dot(eye - cam.v1, n), hp = dot(P - cam.v1, n);
  abc = vec3(0.0);
  if (!(he > 0.0) || hp < 0.0) {
    return 0;  // eye behind the mirror, or the point behind it
  }
  vec3 mirrored = eye - 2.0 * he * n;
  vec3 X = mirrored + (P - mirrored) * (he / (he + hp));  // where the segment crosses the plane
  abc = vec3(dot(cross(cam.v2 - X, cam.v3 - X), n), dot(cross(cam.v3 - X, cam.v1 - X), n),
             dot(cross(cam.v1 - X, cam.v2 - X), n)) / ln;
  bool inside = all(greaterThanEqual(abc, vec3(-bary_tol))) && all(lessThanEqual(abc, vec3(1.0 + bary_tol)));
  return inside ? 1 : 0;
}

void main()
{
  int roots_per_pair = frame.iparams.w;
  int pair = gpu_InstanceIndex / roots_per_pair;
  int root = gpu_InstanceIndex % roots_per_pair;
  vec4 pr = fetch(pairs_tex, pair, frame.iparams.z);
  if (slot >= int(pr.z)) {
    clip_away();
    return;
  }
  int point = int(pr.y) + slot;
  int cam_base = int(pr.x) * 6;
  C3RC cam;
  vec4 t0 = fetch(cams_tex, cam_base, frame.iparams.y);
  cam.v1 = t0.xyz;
  cam.v2 = fetch(cams_tex, cam_base + 1, frame.iparams.y).xyz;
  cam.v3 = fetch(cams_tex, cam_base + 2, frame.iparams.y).xyz;
  cam.d1 = fetch(cams_tex, cam_base + 3, frame.iparams.y).xyz;
  cam.d2 = fetch(cams_tex, cam_base + 4, frame.iparams.y).xyz;
  cam.d3 = fetch(cams_tex, cam_base + 5, frame.iparams.y).xyz;
  vec3 P = (frame.model * vec4(fetch(points_tex, point, frame.iparams.x).xyz, 1.0)).xyz;

  vec3 abc;
  if (t0.w > 0.5) {
    if (root > 0 || planar_project(cam, P, frame.params.z, abc) == 0) {
      clip_away();
      return;
    }
  }
  else {
    vec3 t;
    mat3 bary;
    int count = c3rc_project(cam, P, frame.params.w, frame.params.z, root, t, bary);
    if (root >= count) {
      clip_away();
      return;
    }
    abc = bary[root];
  }
  vec3 B = abc.x * cam.v1 + abc.y * cam.v2 + abc.z * cam.v3;  // where the point shows on the reflector
  vec3 n = mat3(frame.model) * fetch(normals_tex, point, frame.iparams.x).xyz;
  if (frame.light_dir.w > 0.5 && dot(n, P - B) > 0.0) {
    // The point faces away from the mirror: the surface in front of it hides it in the reflection,
    // and culling it keeps it from showing through sampling gaps of that surface.
    clip_away();
    return;
  }
  gl_Position = frame.viewproj * vec4(B, 1.0);
  // Push-back (paper sec. 6): depth is the distance from the point to the reflector, so the reflected
  // point nearest the reflector wins wherever two land on one pixel.
  float depth = clamp(distance(P, B) * frame.params.y, 0.0, 1.0);
  gl_Position.z = (2.0 * depth - 1.0) * gl_Position.w;
  gl_PointSize = frame.params.x;
  vec4 albedo = fetch(colors_tex, point, frame.iparams.x);
  if (frame.light_color.w > 0.5) {
    // Lambert under one sun plus a uniform world: what Cycles' diffuse gives without shadows.
    float cos_l = max(dot(normalize(n), frame.light_dir.xyz), 0.0);
    albedo.rgb *= frame.ambient.rgb + frame.light_color.rgb * cos_l;
  }
  v_color = albedo;
  v_world = P;
}
