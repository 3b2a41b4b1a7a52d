// C3RC construction in compute (addon/core/construction.py's construct_cameras, core/c3rc.py's
// build_c3rcs and its screen tests, in float32): one invocation per reflector triangle. It writes the
// triangle's construction rays (the ray from the eye reflected about each corner's smooth normal, with
// Cycles' tilt where that ray would enter the surface) and why it makes no camera, if it does not.
//
// In:  tris_tex, 6 texels a triangle, 2^10 triangles a row: its corners relative to the mesh's centre
//      (w of the first: 1 when degenerate, decided once in float64 on the CPU), then the corners' smooth
//      normals as given; eye (relative, as the corners), view_proj (of relative positions), screen =
//      (width, height, min_px, 0); reach_tex: n_reach points (relative) whose farthest from a camera
//      bounds how far its reflected points lie (the diffuse objects' box corners).
// Out: rays_img, 4 texels a triangle: d_j.xyz; w of d_0: the code (CODE_*), of d_1: the normal fixes
//      (zero + 4 flipped + 16 tilted corners), of d_2: 1 where a two-sided triangle turned its winding
//      (corners 1 and 2 swapped, as core/orient.py's face_eye); then (the bound of core/refine.py's
//      screening, on the longest edge on screen, rounded up; core/sweeping.py's first_fold, rounded
//      down, -1 for none; core/lod.py's pixels_per_bary, rounded up; 0).
//
// The eye-side test is the one a float32 rounding can turn: where the eye's distance from the plane is
// within that rounding's bound, the triangle is CODE_UNSURE and the CPU decides it in float64.
#define EPS32 1.1920929e-7

void put(int i, int k, vec4 value)
{
  imageStore(rays_img, ivec2((i & ((1 << TRI_SHIFT) - 1)) * 4 + k, i >> TRI_SHIFT), value);
}

// The ray from the eye to corner p reflected about its normal n (unit, facing ng's side), as
// core/c3rc.py's reflect_directions after Cycles' tilt; tilted: the tilt changed the normal.
vec3 construction_ray(vec3 p, vec3 n, vec3 ng, out bool tilted)
{
  vec3 to_p = p - eye.xyz;
  float l = length(to_p);
  vec3 i = l > 0.0 ? to_p / l : -n;
  vec3 m = valid_reflection_normal(ng, -i, n);
  tilted = m != n;
  m = normalize(m);
  return normalize(i - 2.0 * dot(i, m) * m);
}

// core/refine.py's screening: the bound of the camera's error on its longest edge on screen (px),
// from the exact reflected ray at that edge's midpoint, with the diffuse objects' farthest point as
// the reach. The float32 rounding of the rays' chord (a few 1e-6; llvmpipe's normalize is good to 3e-6)
// is added to it, so the bound is never below the float64 one: the CPU's full bound decides the few
// cameras over it.
float screening_bound(vec3 p[3], vec3 d[3], vec3 n[3], vec3 fn, vec2 s[3])
{
  vec3 centre = (p[0] + p[1] + p[2]) / 3.0;
  float radius = max(max(length(p[0] - centre), length(p[1] - centre)), length(p[2] - centre));
  float far2 = 0.0;
  for (int k = 0; k < n_reach; k++) {
    vec3 q = texelFetch(reach_tex, ivec2(k, 0), 0).xyz - centre;
    far2 = max(far2, dot(q, q));
  }
  float reach = (sqrt(far2) + radius) * (1.0 + 1.0e-5);
  float l0 = length(s[0] - s[1]), l1 = length(s[1] - s[2]), l2 = length(s[2] - s[0]);
  bool first = l0 >= l1 && l0 >= l2, second = !first && l1 >= l2;
  int a = first ? 0 : (second ? 1 : 2), b = first ? 1 : (second ? 2 : 0);
  float edge_px = first ? l0 : (second ? l1 : l2);
  vec3 mid = 0.5 * (p[a] + p[b]);
  vec3 nm = normalize(n[a] + n[b]);
  bool unused;
  vec3 dm = construction_ray(mid, nm, fn, unused);
  vec3 lin = normalize(d[a] + d[b]);
  float delta = length(dm - lin) + 1.0e-5, alpha = length(d[a] - d[b]);
  float e = delta * edge_px * reach / (length(p[a] - p[b]) + alpha * reach);
  return isnan(e) || isinf(e) ? 0.0 : e * (1.0 + 1.0e-4);
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= n_tris) {
    return;
  }
  vec4 t0 = tri_texel(i, 0);
  vec3 p[3] = vec3[3](t0.xyz, tri_texel(i, 1).xyz, tri_texel(i, 2).xyz);
  vec3 nrm[3] = vec3[3](tri_texel(i, 3).xyz, tri_texel(i, 4).xyz, tri_texel(i, 5).xyz);
  vec3 e1 = p[1] - p[0], e2 = p[2] - p[0];
  vec3 c = cross(e1, e2);
  float cl = length(c);
  vec3 fn = cl > 0.0 ? c / cl : vec3(0.0);
  float L = max(max(length(p[0] - p[2]), length(e1)), length(p[2] - p[1]));
  float side = dot(fn, eye.xyz - p[0]);
  // The rounding of side: of the corners and the eye (each within EPS32 of its float64 value), of the
  // face normal (relative EPS32 / sin of the corner's angle) and of the dot product.
  float sin_angle = cl / max(length(e1) * length(e2), 1.0e-30);
  float tol = 32.0 * EPS32 * (length(eye.xyz - p[0]) / max(sin_angle, 1.0e-6) + length(p[0]) + length(eye.xyz) + L);
  float turned = 0.0;
  int code = CODE_KEEP;
  if (t0.w > 0.5) {
    code = CODE_DEGENERATE;
  } else if (abs(side) <= tol) {
    code = CODE_UNSURE;
  } else if (side < 0.0 && two_sided != 0) {
    // face_eye: corners 1 and 2 swap, so the face normal turns to the eye
    vec3 q = p[1];
    p[1] = p[2];
    p[2] = q;
    q = nrm[1];
    nrm[1] = nrm[2];
    nrm[2] = q;
    fn = -fn;
    turned = 1.0;
  } else if (side < 0.0) {
    code = CODE_BACKFACING;
  }
  if (code != CODE_KEEP) {
    put(i, 0, vec4(0.0, 0.0, 0.0, float(code)));
    put(i, 1, vec4(0.0));
    put(i, 2, vec4(0.0, 0.0, 0.0, turned));
    put(i, 3, vec4(0.0));
    return;
  }
  // The screen tests (core/construction.py's screen_filter).
  vec4 clip[3];
  bool right = true, left = true, top = true, bottom = true, near = true, behind = true, in_front = true;
  for (int j = 0; j < 3; j++) {
    vec4 q = view_proj * vec4(p[j], 1.0);
    clip[j] = q;
    right = right && q.x > q.w;
    left = left && q.x < -q.w;
    top = top && q.y > q.w;
    bottom = bottom && q.y < -q.w;
    near = near && q.z < -q.w;
    behind = behind && q.w <= 0.0;
    in_front = in_front && q.w > 0.0;
  }
  bool off = right || left || top || bottom || near || behind;
  if (off) {
    code = CODE_OFF_SCREEN;
  }
  vec2 s[3];
  float area = 0.0;
  if (!off && in_front) {
    for (int j = 0; j < 3; j++) {
      s[j] = clip[j].xy / clip[j].w * (0.5 * screen.xy);
    }
    vec2 a = s[1] - s[0], b = s[2] - s[0];
    area = 0.5 * abs(a.x * b.y - a.y * b.x);
    if (area < screen.z) {
      code = CODE_SMALL;
    }
  }
  // The corners' normals as build_c3rcs fixes them: a zero one becomes the face normal, one against it
  // turns; then Cycles' tilt.
  float zero = 0.0, flipped = 0.0, tilted = 0.0;
  vec3 d[3], fixed_n[3];
  for (int j = 0; j < 3; j++) {
    vec3 n = nrm[j];
    float l = length(n);
    if (!(l > 0.0)) {
      n = fn;
      zero += 1.0;
    } else {
      n /= l;
    }
    if (dot(n, fn) < 0.0) {
      n = -n;
      flipped += 1.0;
    }
    bool t;
    fixed_n[j] = n;
    d[j] = construction_ray(p[j], n, fn, t);
    tilted += t ? 1.0 : 0.0;
  }
  put(i, 0, vec4(d[0], float(code)));
  put(i, 1, vec4(d[1], zero + 4.0 * flipped + 16.0 * tilted));
  put(i, 2, vec4(d[2], turned));
  float err = 0.0, fold = -1.0, ppb = 0.0;
  if (code == CODE_KEEP) {
    if (in_front && area >= 4.0 * screen.z) {
      err = screening_bound(p, d, fixed_n, fn, s);
    }
    float rel_e = corner_rounding(p);
    fold = first_fold(p, d, L, rel_e);
    ppb = pixels_per_bary(p, rel_e);
  }
  put(i, 3, vec4(err, fold, ppb, 0.0));
}
