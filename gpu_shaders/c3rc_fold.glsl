// The bounds the construction computes for each camera it makes (c3rc_construct.comp.glsl) and for the
// cameras refinement makes (c3rc_camera_bounds.comp.glsl): core/sweeping.py's first fold, never after
// it, and core/lod.py's pixels per barycentric unit, never below it. The shader that includes this
// declares view_proj (of the corners' relative positions) and screen (width, height in xy).

// The corners' float32 rounding (each within float32's epsilon of its size) relative to the shortest
// edge: how far the edges the bounds below are computed from may be off, relatively.
float corner_rounding(vec3 p[3])
{
  float short_edge = min(min(length(p[0] - p[2]), length(p[1] - p[0])), length(p[2] - p[1]));
  float size = max(max(length(p[0]), length(p[1])), length(p[2]));
  return 8.0 * 1.1920929e-7 * (1.0 + size / max(short_edge, 1.0e-30));
}

// The first s >= 0 where g(s) = a + b s + c s^2 may be negative when each coefficient may be its
// tol too large: the first root of the lower envelope, by the cancellation-free pair of roots q / C
// and A / q; -1 where it stays positive.
float first_negative(vec3 g, vec3 tol)
{
  float A = g.x - tol.x, B = g.y - tol.y, C = g.z - tol.z;
  if (A <= 0.0) {
    return 0.0;
  }
  if (C == 0.0) {
    return B < 0.0 ? A / -B : -1.0;
  }
  float disc = B * B - 4.0 * A * C;
  if (disc < 0.0 || (C > 0.0 && B >= 0.0)) {
    return -1.0;  // no real root, or both roots negative
  }
  float q = -0.5 * (B + (B >= 0.0 ? 1.0 : -1.0) * sqrt(disc));
  // C > 0 (and B < 0): both roots positive, A / q the smaller; C < 0: one positive root
  return C > 0.0 || B < 0.0 ? A / q : q / C;
}

// core/sweeping.py's first_fold of the camera (p, d) with longest edge L, never after it. The
// reference analyses these rays renormalised in float64 (each within 3e-6 of the GPU's: llvmpipe's
// normalize), so each coefficient d_j . n_k may differ by that relative to |n_k|, by the rays'
// differences' change through the base edges (n1) and each other (n2), and by the corners' own
// rounding relative to the edges (rel_e, through n0 and n1).
float first_fold(vec3 p[3], vec3 d[3], float L, float rel_e)
{
  vec3 e1 = (p[1] - p[0]) / L, e2 = (p[2] - p[0]) / L, D1 = d[1] - d[0], D2 = d[2] - d[0];
  vec3 n0 = cross(e1, e2), n1 = cross(e1, D2) + cross(D1, e2), n2 = cross(D1, D2);
  float r = 1.0e-5, e = length(e1) + length(e2), D = length(D1) + length(D2);
  vec3 tol = vec3(length(n0) * (r + 4.0 * rel_e), length(n1) * r + 2.0 * r * e + 4.0 * rel_e * e * D,
                  length(n2) * r + 2.0 * r * D) + 1.0e-9;
  float s = -1.0;
  for (int j = 0; j < 3; j++) {
    float sj = first_negative(vec3(dot(d[j], n0), dot(d[j], n1), dot(d[j], n2)), tol);
    s = sj >= 0.0 && (s < 0.0 || sj < s) ? sj : s;
  }
  return s < 0.0 ? -1.0 : s * L * (1.0 - 1.0e-4);
}

// core/lod.py's pixels_per_bary, never below it: the largest singular value over the corners of the
// screen Jacobian times the base edges, times the ratio of the corners' largest to smallest clip w.
float pixels_per_bary(vec3 p[3], float rel_e)
{
  vec3 e1 = p[1] - p[0], e2 = p[2] - p[0];
  vec3 row0 = vec3(view_proj[0][0], view_proj[1][0], view_proj[2][0]);
  vec3 row1 = vec3(view_proj[0][1], view_proj[1][1], view_proj[2][1]);
  vec3 row3 = vec3(view_proj[0][3], view_proj[1][3], view_proj[2][3]);
  float px = 0.0, w_min = 1.0e38, w_max = 0.0;
  for (int j = 0; j < 3; j++) {
    vec4 c = view_proj * vec4(p[j], 1.0);
    if (!(c.w > 0.0)) {
      return 1.0 / 0.0;  // reaches behind the eye
    }
    vec3 jx = (row0 * c.w - c.x * row3) / (c.w * c.w) * (0.5 * screen.x);
    vec3 jy = (row1 * c.w - c.y * row3) / (c.w * c.w) * (0.5 * screen.y);
    float a = dot(jx, e1), b = dot(jx, e2), cc = dot(jy, e1), dd = dot(jy, e2);
    float g00 = a * a + b * b, g11 = cc * cc + dd * dd, g01 = a * cc + b * dd;
    float tr = g00 + g11, det = g00 * g11 - g01 * g01;
    px = max(px, sqrt(max(0.5 * (tr + sqrt(max(tr * tr - 4.0 * det, 0.0))), 0.0)));
    w_min = min(w_min, c.w);
    w_max = max(w_max, c.w);
  }
  return px * w_max / w_min * (1.0 + 1.0e-5 + 4.0 * rel_e);
}
