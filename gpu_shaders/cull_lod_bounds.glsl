// The level of detail's per-camera bounds (addon/core/lod.py's camera_bounds with the root box) in
// float32, for cull_setup.comp.glsl: the terms node_magnification (cull_level.comp.glsl) reads, and the
// binned bounds over the camera's t-range with their sparse table of maxima. Each bound only ever comes
// out larger than the float64 one's (rounding allowances on the determinant and the result): a node
// is drawn as its representative only where the reference would allow it too, up to those ulps.
// The edges and directions are translation-free, so the base may be given relative to any point c.

#define LOD_LEVELS 5   // sparse-table levels: maxima over 1, 2, 4, 8, 16 bins
#define REL_DET 1.0e-5 // float32 allowance on the determinant, relative to its terms' magnitudes
#define REL_MAG 1.0e-5 // and on the bound

vec3 lod_quadratic(vec3 g, vec3 h)
{
  return vec3(dot(g, g), 2.0 * dot(g, h), dot(h, h));
}

float lod_at(vec3 coef, float t)
{
  return coef.x + coef.y * t + coef.z * t * t;
}

// Minimum of a + b t + c t^2 over [lo, hi] (lod.py's _min_on).
float lod_min_on(vec3 coef, float lo, float hi)
{
  float best = min(lod_at(coef, lo), lod_at(coef, hi));
  if (coef.z > 0.0) {
    float ts = -coef.y / (2.0 * coef.z);
    if (ts > lo && ts < hi) {
      best = min(best, lod_at(coef, ts));
    }
  }
  return best;
}

struct LodTerms {
  vec3 q[3];   // det(E1 + t F1, E2 + t F2, d_i) as quadratics in t
  vec3 n1[3];  // |(E1 + t F1) x d_i|^2
  vec3 n2[3];  // |(E2 + t F2) x d_i|^2
  float q_scale[3];  // magnitudes of the determinant's terms: |C0| |d_i|, |C1| |d_i|, |C2| |d_i|
  vec3 q_mag[3];
  float pixels;
};

// Upper bound of pixels per object unit for points with ray parameter in [lo, hi] (lod.py's
// interval_magnification); inf where the determinant may vanish (fold, focus).
float lod_interval(LodTerms s, float lo, float hi)
{
  float mid = 0.5 * (lo + hi);
  float sgn = lod_at(s.q[0], mid) >= 0.0 ? 1.0 : -1.0;
  float det_min = 1.0 / 0.0, det_err = 0.0, num1 = 0.0, num2 = 0.0;
  for (int i = 0; i < 3; i++) {
    det_min = min(det_min, lod_min_on(sgn * s.q[i], lo, hi));
    det_err = max(det_err, lod_at(s.q_mag[i], hi));  // t >= 0: largest at the interval's end
    num1 = max(num1, max(lod_at(s.n1[i], lo), lod_at(s.n1[i], hi)));
    num2 = max(num2, max(lod_at(s.n2[i], lo), lod_at(s.n2[i], hi)));
  }
  det_min -= REL_DET * det_err;
  float mag = s.pixels * sqrt(num1 + num2) * (1.0 + REL_MAG) / det_min;
  return det_min > 0.0 && !isinf(mag) && !isnan(mag) ? mag : 1.0 / 0.0;
}

// Writes the camera's LOD_TEXELS rows at lod_img[cam * LOD_TEXELS ...]: u + u_min; u_max, b_min,
// b_max, pixels; t0, scale, log_ratio; the LOD_LEVELS x BINS table (gpu/cull.py's _lod_rows layout).
void lod_bounds(int cam, vec3 c, vec3 v[3], vec3 d[3], float pixels)
{
  vec3 s3 = d[0] + d[1] + d[2];
  vec3 u = s3 / max(length(s3), 1.0e-30);
  float u_min = 1.0 / 0.0, u_max = -1.0 / 0.0, b_min = 1.0 / 0.0, b_max = -1.0 / 0.0;
  float uc = dot(u, c);
  for (int i = 0; i < 3; i++) {
    u_min = min(u_min, dot(u, d[i]));
    u_max = max(u_max, dot(u, d[i]));
    b_min = min(b_min, uc + dot(u, v[i]));
    b_max = max(b_max, uc + dot(u, v[i]));
  }
  vec3 e1 = v[1] - v[0], e2 = v[2] - v[0], f1 = d[1] - d[0], f2 = d[2] - d[0];
  vec3 c0 = cross(e1, e2), c1 = cross(e1, f2) + cross(f1, e2), c2 = cross(f1, f2);
  float m1 = length(e1) * length(f2) + length(f1) * length(e2);  // |C1| without its cancellation
  LodTerms s;
  for (int i = 0; i < 3; i++) {
    s.q[i] = vec3(dot(c0, d[i]), dot(c1, d[i]), dot(c2, d[i]));
    float dl = length(d[i]);
    s.q_mag[i] = vec3(length(c0) * dl, m1 * dl, length(c2) * dl);
    s.n1[i] = lod_quadratic(cross(e1, d[i]), cross(f1, d[i]));
    s.n2[i] = lod_quadratic(cross(e2, d[i]), cross(f2, d[i]));
  }
  s.pixels = pixels;

  // The root box's t-range, as node_magnification computes a node's (the same rounding allowance).
  bool ok = u_min > 0.0;
  float p_hi = dot(max(u * root_lo, u * root_hi), vec3(1.0)), p_lo = dot(min(u * root_lo, u * root_hi), vec3(1.0));
  float slack = REL32 * (dot(abs(u), max(abs(root_lo), abs(root_hi))) + abs(b_min) + abs(b_max));
  float t_lo = ok ? max((p_lo - slack - b_max) / u_max, 0.0) : 0.0;
  float t_hi = ok ? max((p_hi + slack - b_min) / u_min, t_lo) : 0.0;
  float edge = max(length(e1), length(e2));
  float scale = max(edge, 1.0e-12 * max(t_hi, 1.0));
  float lr = log(((ok ? t_hi - t_lo : 0.0) + scale) / scale) / float(BINS);

  float tab[LOD_LEVELS * BINS];
  float prev = t_lo;
  for (int k = 0; k < BINS; k++) {
    float next = k + 1 == BINS ? t_hi : t_lo - scale + scale * exp(lr * float(k + 1));
    tab[k] = ok ? lod_interval(s, prev, max(next, prev)) : 1.0 / 0.0;
    prev = max(next, prev);
  }
  int width = 1;
  for (int level = 1; level < LOD_LEVELS; level++) {  // level j: the maximum over 2^j bins from k
    for (int k = 0; k < BINS; k++) {
      float here = tab[(level - 1) * BINS + k];
      tab[level * BINS + k] = k < BINS - width ? max(here, tab[(level - 1) * BINS + k + width]) : here;
    }
    width *= 2;
  }
  int base = cam * LOD_TEXELS;
  imageStore(lod_img, xy_of(base), vec4(u, u_min));
  imageStore(lod_img, xy_of(base + 1), vec4(u_max, b_min, b_max, pixels));
  imageStore(lod_img, xy_of(base + 2), vec4(t_lo, scale, lr, 0.0));
  for (int k = 0; k < LOD_LEVELS * BINS / 4; k++) {
    imageStore(lod_img, xy_of(base + 3 + k), vec4(tab[4 * k], tab[4 * k + 1], tab[4 * k + 2], tab[4 * k + 3]));
  }
}
