// A sample's footprint on screen through a C3RC, shared by the leaf probe and the projection pass
// (which thin oversampled leaves with it) and the splat pass (which sizes the splat with it).

// A thinned leaf draws at least MIN_KEPT of its points (gpu_shaders.MIN_KEPT): one point standing
// for a whole leaf has a splat wider than the leaf and blurs its edge (the dense box in a sphere
// mirror, tests/test_render.py: 0.9 % holes with 8, 0.6 % with 16, 0.3 % drawing every point); the
// level of detail's representatives stand for whole nodes where those are small enough.

// How many of a leaf's count points to draw where one of its samples covers cell px^2 of the screen:
// one per thin_px2 of screen, at least MIN_KEPT (or all of them).
float thinned_count(float cell, float count)
{
  return max(ceil(min(cell / frame.thin_px2, 1.0) * count), min(count, MIN_KEPT));
}

// The sample's footprint on screen: F (columns s1, s2) maps an offset of one sample spacing sp along
// the point's two tangents (normal n) to pixels, through the camera (the projection's Jacobian, see
// addon/core/footprint.py) and the view; dd is the push-back depth's change |P - B| over those two
// offsets (world units: P moves by the offset, B by its image on the base). Returns false where the
// projection folds (unbounded).
bool footprint(C3RC cam, vec3 abc, vec3 P, float t, vec3 n, vec3 B, float sp, out vec2 s1, out vec2 s2,
               out vec2 dd)
{
  s1 = s2 = dd = vec2(0.0);
  vec3 E1 = cam.v2 - cam.v1, E2 = cam.v3 - cam.v1;
  mat3 A = mat3(E1 + t * (cam.d2 - cam.d1), E2 + t * (cam.d3 - cam.d1),
                abc.x * cam.d1 + abc.y * cam.d2 + abc.z * cam.d3);
  float det = determinant(A);
  float size = dot(A[0], A[0]) + dot(A[1], A[1]) + dot(A[2], A[2]);
  if (!(abs(det) > 1.0e-6 * pow(size, 1.5))) {
    return false;
  }
  mat3 Ai = inverse(A);
  vec3 h = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
  vec3 t1 = normalize(cross(n, h)), t2 = cross(n, t1);
  vec3 g1 = Ai * (sp * t1), g2 = Ai * (sp * t2);  // (d beta, d gamma, dt) per spacing
  vec3 dB1 = E1 * g1.x + E2 * g1.y, dB2 = E1 * g2.x + E2 * g2.y;
  vec3 u = normalize(P - B);
  dd = vec2(dot(u, sp * t1 - dB1), dot(u, sp * t2 - dB2));
  vec4 c = frame.viewproj * vec4(B, 1.0);
  vec4 c1 = frame.viewproj * vec4(dB1, 0.0), c2 = frame.viewproj * vec4(dB2, 0.0);
  vec2 half_size = 0.5 * vec2(frame.width, frame.height);
  s1 = (c1.xy * c.w - c.xy * c1.w) / (c.w * c.w) * half_size;
  s2 = (c2.xy * c.w - c.xy * c2.w) / (c.w * c.w) * half_size;
  return true;
}

// Every valid projection of P through the camera, one code path for the leaf probe and pass 1a:
// the pinhole's one where the camera is planar (its t where the construction rays meet P, so the
// footprint above holds), else the cubic's, at most max_roots. Returns how many; their t in t3 and
// barycentrics in b0, b1, b2.
int c3rc_roots(C3RC cam, bool planar, vec3 P, int max_roots, float slack, out vec3 t3, out vec3 b0,
               out vec3 b1, out vec3 b2)
{
  if (!planar) {
    return c3rc_project_all(cam, P, max_roots, slack, t3, b0, b1, b2);
  }
  b1 = b2 = vec3(0.0);
  int n_valid = c3rc_planar_project(cam, P, frame.eye.xyz, slack, b0) ? 1 : 0;
  vec3 D = b0.x * cam.d1 + b0.y * cam.d2 + b0.z * cam.d3;
  t3 = vec3(dot(P - (b0.x * cam.v1 + b0.y * cam.v2 + b0.z * cam.v3), D) / max(dot(D, D), 1.0e-30), 0.0, 0.0);
  return n_valid;
}
