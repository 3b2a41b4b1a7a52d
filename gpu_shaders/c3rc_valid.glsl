// Cycles' correction of a smooth normal whose mirror direction would point into the surface
// (core/valid_reflection.py, its float64 twin): the traced second hits and the composite's own
// reflection use it, as the construction rays do (core/c3rc.py).

// Cycles' ensure_valid_specular_reflection (see core/valid_reflection.py): unit geometric normal ng
// facing the viewer, unit direction to the viewer i, unit smooth normal n.
vec3 valid_reflection_normal(vec3 ng, vec3 i, vec3 n)
{
  vec3 r = 2.0 * dot(n, i) * n - i;
  float iz = dot(i, ng);
  float threshold = min(0.9 * iz, 0.01);
  if (dot(ng, r) >= threshold) {
    return n;
  }
  vec3 x = n - dot(n, ng) * ng;
  float len = length(x);
  x = len > 1.0e-7 ? x / len : n;
  float ix = dot(i, x);
  float a = ix * ix + iz * iz;
  float b = 2.0 * (a + iz * threshold);
  float c = (threshold + iz) * (threshold + iz);
  float root = sqrt(max(b * b - 4.0 * a * c, 0.0));
  float nz2 = a > 0.0 ? clamp(0.25 * (ix < 0.0 ? b + root : b - root) / a, 0.0, 1.0) : 1.0;
  return sqrt(1.0 - nz2) * x + sqrt(nz2) * ng;
}
