// C3RC projection in float32, mirroring addon/core/cubic.py and addon/core/projection.py so that the
// GPU and the numpy reference agree: Blinn's homogeneous cubic, guarded Newton polish on the
// sweeping-triangle determinant, barycentrics from signed sub-areas.

// C3RC_RMAX, C3RC_T_MIN_REL and C3RC_BARY_TOL come from addon/core/contract.py (create-info defines).
#define C3RC_SQRT3_2 0.8660254037844386

struct C3RC {
  vec3 v1, v2, v3;  // base (the reflector triangle)
  vec3 d1, d2, d3;  // unit construction-ray directions
};

vec3 c3rc_poly(vec4 a, vec3 s)  // value of a.w s^3 + a.z s^2 + a.y s + a.x for three s
{
  return ((a.w * s + a.z) * s + a.y) * s + a.x;
}

vec3 c3rc_dpoly(vec4 a, vec3 s)
{
  return (3.0 * a.w * s + 2.0 * a.z) * s + a.y;
}

// Real roots of c.w s^3 + c.z s^2 + c.y s + c.x; returns the number found (0..3), roots ascending.
int c3rc_solve_cubic(vec4 c, out vec3 roots)
{
  roots = vec3(0.0);
  float scale = max(max(abs(c.x), abs(c.y)), max(abs(c.z), abs(c.w)));
  if (!(scale > 0.0)) {
    return 0;
  }
  float A = c.w / scale, B = c.z / scale / 3.0, C = c.y / scale / 3.0, D = c.x / scale;
  float d1 = A * C - B * B, d2 = A * D - B * C, d3 = B * D - C * C;
  float disc = 4.0 * d1 * d3 - d2 * d2;
  vec3 xs, ws;
  if (disc >= 0.0) {
    float sq = sqrt(max(disc, 0.0));
    float DA = -2.0 * B * d1 + A * d2;
    float thA = abs(atan(A * sq, -DA)) / 3.0;
    float rA = 2.0 * sqrt(max(-d1, 0.0));
    float x1A = rA * cos(thA);
    float x3A = rA * (-0.5 * cos(thA) - C3RC_SQRT3_2 * sin(thA));
    float xtL = (x1A + x3A > 2.0 * B) ? x1A : x3A;
    float xL = xtL - B, wL = A;
    float DD = -D * d2 + 2.0 * C * d3;
    float thD = abs(atan(D * sq, -DD)) / 3.0;
    float rD = 2.0 * sqrt(max(-d3, 0.0));
    float x1D = rD * cos(thD);
    float x3D = rD * (-0.5 * cos(thD) - C3RC_SQRT3_2 * sin(thD));
    float xtS = (x1D + x3D < 2.0 * C) ? x1D : x3D;
    float xS = -D, wS = xtS + C;
    float E = wL * wS, F = -xL * wS - wL * xS, G = xL * xS;
    xs = vec3(xL, C * F - B * G, xS);
    ws = vec3(wL, -B * F + C * E, wS);
  }
  else {
    bool useA = B * B * B * D >= A * C * C * C;
    float At = useA ? A : D;
    float Cb = useA ? d1 : d3;
    float Db = useA ? (-2.0 * B * d1 + A * d2) : (-D * d2 + 2.0 * C * d3);
    float T0 = -sign(Db) * abs(At) * sqrt(max(-disc, 0.0));
    if (Db == 0.0) {
      T0 = -abs(At) * sqrt(max(-disc, 0.0));
    }
    float T1 = -Db + T0;
    float h = T1 / 2.0;
    float p = sign(h) * pow(abs(h), 1.0 / 3.0);
    float q = (T1 == T0) ? -p : -Cb / (p == 0.0 ? 1.0 : p);
    float den = p * p + q * q + Cb;
    float xt1 = (Cb <= 0.0) ? p + q : -Db / (den == 0.0 ? 1.0 : den);
    xs = vec3(useA ? xt1 - B : -D, 0.0, 0.0);
    ws = vec3(useA ? A : xt1 + C, 0.0, 0.0);
  }
  // Finite roots only: |x / w| <= RMAX, else a root at infinity (the degree drops).
  bvec3 ok = lessThan(abs(xs), abs(ws) * C3RC_RMAX);
  vec3 s = vec3(ok.x ? xs.x / ws.x : 0.0, ok.y ? xs.y / ws.y : 0.0, ok.z ? xs.z / ws.z : 0.0);
  // Two guarded Newton steps on the normalised polynomial.
  vec4 a = vec4(D, 3.0 * C, 3.0 * B, A);
  vec3 pv = c3rc_poly(a, s), dpv = c3rc_dpoly(a, s);
  for (int it = 0; it < 2; it++) {
    vec3 sn = s - pv / mix(dpv, vec3(1.0), equal(dpv, vec3(0.0)));
    vec3 pn = c3rc_poly(a, sn), dpn = c3rc_dpoly(a, sn);
    bvec3 better = bvec3(vec3(ok) * vec3(notEqual(dpv, vec3(0.0))) *
                         vec3(lessThanEqual(abs(pn), abs(pv))) * vec3(lessThanEqual(abs(sn), vec3(C3RC_RMAX))));
    s = mix(s, sn, vec3(better));
    pv = mix(pv, pn, vec3(better));
    dpv = mix(dpv, dpn, vec3(better));
  }
  // Sort ascending with unused slots last.
  vec3 key = vec3(ok.x ? s.x : 3.0e38, ok.y ? s.y : 3.0e38, ok.z ? s.z : 3.0e38);
  if (key.x > key.y) { key.xy = key.yx; }
  if (key.y > key.z) { key.yz = key.zy; }
  if (key.x > key.y) { key.xy = key.yx; }
  int n = int(ok.x) + int(ok.y) + int(ok.z);
  roots = vec3(n > 0 ? key.x : 0.0, n > 1 ? key.y : 0.0, n > 2 ? key.z : 0.0);
  return n;
}

// Barycentrics inside the base triangle within the contract's tolerance, widened by `slack`.
bool c3rc_inside(vec3 abc, float slack)
{
  float tol = C3RC_BARY_TOL + slack;
  return all(greaterThanEqual(abc, vec3(-tol))) && all(lessThanEqual(abc, vec3(1.0 + tol)));
}

bool c3rc_inside(vec3 abc)
{
  return c3rc_inside(abc, 0.0);
}

// f(s) = det[e1(s), e2(s), W - s d1] and its derivative, in units of L relative to v1.
// a d - b c to about one rounding even under cancellation: the sweeping triangle's normal of a
// sliver cancels catastrophically otherwise, as addon/core/projection.py's _det2 says. Dekker's
// exact products (Veltkamp splits), not fma: Mesa's llvmpipe and lavapipe lower fma to a multiply
// and an add, which leaves the error term zero (measured by `c3rc stability --gpu` on slivers).
// `precise` keeps the compiler from folding c - (c - a) to a or fusing the products.
void c3rc_split(float a, out float hi, out float lo)
{
  precise float c = 4097.0 * a;
  precise float h = c - (c - a);
  hi = h;
  lo = a - h;
}

float c3rc_two_prod_err(float a, float b, float p)  // a b - p exactly, for p = fl(a b)
{
  float ah, al, bh, bl;
  c3rc_split(a, ah, al);
  c3rc_split(b, bh, bl);
  precise float e = ((ah * bh - p) + ah * bl + al * bh) + al * bl;
  return e;
}

float c3rc_det2(float a, float b, float c, float d)  // a d - b c
{
  precise float ad = a * d;
  precise float bc = b * c;
  precise float r = (ad - bc) + (c3rc_two_prod_err(a, d, ad) - c3rc_two_prod_err(b, c, bc));
  return r;
}

vec3 c3rc_cross_exact(vec3 a, vec3 b)
{
  return vec3(c3rc_det2(a.y, a.z, b.y, b.z), c3rc_det2(a.z, a.x, b.z, b.x), c3rc_det2(a.x, a.y, b.x, b.y));
}

vec2 c3rc_sweep_det(vec3 r2, vec3 r3, vec3 D1, vec3 D2, vec3 d1, vec3 w, float s)
{
  vec3 e1 = r2 + s * D1, e2 = r3 + s * D2, q = w - s * d1;
  vec3 n = c3rc_cross_exact(e1, e2);
  return vec2(dot(n, q), dot(cross(D1, e2) + cross(e1, D2), q) - dot(n, d1));
}

float c3rc_f(vec3 r2, vec3 r3, vec3 D1, vec3 D2, vec3 d1, vec3 w, float s)
{
  return c3rc_sweep_det(r2, r3, D1, D2, d1, w, s).x;
}

// Near a double root (a fold of the view volume) the closed form is ill-conditioned: float32
// rounding turns two close real roots into a complex pair, or sends both slots to one root. Where
// the cubic at one of its critical points c* is below 1e-2 of the size of its terms, the roots left
// and right of c* are searched in [c* - D, c*] and [c*, c* + D] (D the distance between the critical
// points) by bracketing the accurate geometric f, Newton steps falling back to bisection; other roots
// keep the closed form. The same step as addon/core/projection.py's _near_double.
int c3rc_near_double(vec4 c, vec3 r2, vec3 r3, vec3 D1, vec3 D2, vec3 d1, vec3 w, int n, inout vec3 s)
{
  float qa = 3.0 * c.w, qb = 2.0 * c.z, qc = c.y;  // p'(x) = qa x^2 + qb x + qc
  float disc = qb * qb - 4.0 * qa * qc;
  if (qa == 0.0 || !(disc > 0.0)) {
    return n;
  }
  float q = -0.5 * (qb + (qb >= 0.0 ? 1.0 : -1.0) * sqrt(disc));
  if (q == 0.0) {
    return n;
  }
  vec2 cr = vec2(q / qa, qc / q);
  vec2 ax = abs(cr);
  vec2 size = ((abs(c.w) * ax + abs(c.z)) * ax + abs(c.y)) * ax + abs(c.x);
  vec2 pc = abs(((c.w * cr + c.z) * cr + c.y) * cr + c.x);
  bvec2 sus = lessThanEqual(pc, 1.0e-2 * size);
  if (!any(sus)) {
    return n;
  }
  vec2 rel = pc / mix(size, vec2(1.0), equal(size, vec2(0.0)));
  float cstar = rel.x <= rel.y ? cr.x : cr.y;
  float span = abs(cr.y - cr.x);
  vec2 lo = vec2(cstar - span, cstar), hi = vec2(cstar, cstar + span);
  vec2 flo = vec2(c3rc_f(r2, r3, D1, D2, d1, w, lo.x), c3rc_f(r2, r3, D1, D2, d1, w, lo.y));
  vec2 fhi = vec2(c3rc_f(r2, r3, D1, D2, d1, w, hi.x), c3rc_f(r2, r3, D1, D2, d1, w, hi.y));
  bvec2 has = lessThanEqual(sign(flo) * sign(fhi), vec2(0.0));
  // Start from a closed-form root inside the bracket, else from the parabola at c*.
  float curv = abs(6.0 * c.w * cstar + 2.0 * c.z);
  float pcs = abs(((c.w * cstar + c.z) * cstar + c.y) * cstar + c.x);
  float h = min(sqrt(2.0 * pcs / (curv > 0.0 ? curv : 1.0)), 0.5 * span);
  vec2 x = vec2(cstar - h, cstar + h);
  for (int k = 0; k < 3; k++) {
    if (k < n) {
      bvec2 use = bvec2(s[k] >= lo.x && s[k] <= hi.x, s[k] >= lo.y && s[k] <= hi.y);
      x = mix(x, vec2(s[k]), vec2(use));
    }
  }
  vec2 fx = vec2(c3rc_f(r2, r3, D1, D2, d1, w, x.x), c3rc_f(r2, r3, D1, D2, d1, w, x.y));
  vec2 best = x, fbest = abs(fx);
  for (int it = 0; it < 12; it++) {
    bvec2 left = equal(sign(fx), sign(flo));
    lo = mix(lo, x, vec2(left));
    flo = mix(flo, fx, vec2(left));
    hi = mix(x, hi, vec2(left));
    vec2 df = (3.0 * c.w * x + 2.0 * c.z) * x + c.y;
    vec2 xn = x - fx / mix(df, vec2(1.0), equal(df, vec2(0.0)));
    bvec2 inside = bvec2(vec2(greaterThanEqual(xn, lo)) * vec2(lessThanEqual(xn, hi)) *
                         vec2(lessThan(abs(xn), vec2(C3RC_RMAX))));
    x = mix(0.5 * (lo + hi), xn, vec2(inside));
    fx = vec2(c3rc_f(r2, r3, D1, D2, d1, w, x.x), c3rc_f(r2, r3, D1, D2, d1, w, x.y));
    bvec2 better = lessThan(abs(fx), fbest);
    best = mix(best, x, vec2(better));
    fbest = mix(fbest, abs(fx), vec2(better));
  }
  // The bracketed roots, and the closed-form roots outside the searched range, ascending.
  vec3 out_s = vec3(3.0e38);
  int m = 0;
  float cand[5] = float[5](best.x, best.y, s.x, s.y, s.z);
  bool ok[5] = bool[5](has.x, has.y, n > 0 && (s.x < cstar - span || s.x > cstar + span),
                       n > 1 && (s.y < cstar - span || s.y > cstar + span),
                       n > 2 && (s.z < cstar - span || s.z > cstar + span));
  for (int k = 0; k < 5; k++) {
    if (ok[k]) {  // keep the three smallest, ascending
      out_s.z = min(out_s.z, cand[k]);
      if (out_s.z < out_s.y) { out_s.yz = out_s.zy; }
      if (out_s.y < out_s.x) { out_s.xy = out_s.yx; }
      m++;
    }
  }
  m = min(m, 3);
  s = vec3(m > 0 ? out_s.x : 0.0, m > 1 ? out_s.y : 0.0, m > 2 ? out_s.z : 0.0);
  return m;
}

// The valid projections of world point P through camera cam, in ascending t, up to `limit` of them:
// returns how many, with their t and barycentrics (slots past the count are zero). The compute path
// takes all three from one solve; a vertex drawing root slot `want` stops at want + 1. (The slots are
// written through if-chains: a dynamically indexed output is slow on software drivers.)
// Valid: t >= C3RC_T_MIN_REL L and barycentrics within C3RC_BARY_TOL (the contract) plus `slack`
// (a level-of-detail representative may land just outside the camera that holds its points).
int c3rc_project_all(C3RC cam, vec3 P, int limit, float slack, out vec3 t_out, out vec3 b0, out vec3 b1,
                     out vec3 b2)
{
  t_out = vec3(0.0);
  b0 = b1 = b2 = vec3(0.0);
  vec3 E1 = cam.v2 - cam.v1, E2 = cam.v3 - cam.v1;
  float L = max(max(length(E1), length(E2)), length(cam.v3 - cam.v2));
  vec3 r2 = E1 / L, r3 = E2 / L;
  vec3 D1 = cam.d2 - cam.d1, D2 = cam.d3 - cam.d1;
  vec3 n0 = cross(r2, r3), n1 = cross(r2, D2) + cross(D1, r3), n2 = cross(D1, D2);
  vec3 w = (P - cam.v1) / L;
  vec4 coef = vec4(dot(n0, w), dot(n1, w) - dot(n0, cam.d1), dot(n2, w) - dot(n1, cam.d1), -dot(n2, cam.d1));
  vec3 s;
  int nreal = c3rc_solve_cubic(coef, s);
  nreal = c3rc_near_double(coef, r2, r3, D1, D2, cam.d1, w, nreal, s);
  int count = 0;
  for (int k = 0; k < 3; k++) {
    if (k >= nreal || count >= limit) {
      break;
    }
    float sk = s[k];
    vec2 f = c3rc_sweep_det(r2, r3, D1, D2, cam.d1, w, sk);
    for (int it = 0; it < 2; it++) {
      float sn = sk - f.x / (f.y == 0.0 ? 1.0 : f.y);
      vec2 fn = c3rc_sweep_det(r2, r3, D1, D2, cam.d1, w, sn);
      if (f.y != 0.0 && abs(fn.x) <= abs(f.x)) {
        sk = sn;
        f = fn;
      }
    }
    vec3 u1 = sk * cam.d1, u2 = r2 + sk * cam.d2, u3 = r3 + sk * cam.d3;
    vec3 q1 = u1 - w, q2 = u2 - w, q3 = u3 - w;
    vec3 n = cross(u2 - u1, u3 - u1);
    vec3 abc = vec3(dot(cross(q2, q3), n), dot(cross(q3, q1), n), dot(cross(q1, q2), n));
    float tot = abc.x + abc.y + abc.z;
    if (!(abs(tot) > 0.0)) {
      continue;
    }
    abc /= tot;
    if (c3rc_inside(abc, slack) && sk >= C3RC_T_MIN_REL) {
      if (count == 0) {
        t_out.x = sk * L;
        b0 = abc;
      }
      else if (count == 1) {
        t_out.y = sk * L;
        b1 = abc;
      }
      else {
        t_out.z = sk * L;
        b2 = abc;
      }
      count++;
    }
  }
  return count;
}

// Whether a point P with normal n faces away from every point of cam's base widened by `slack`
// (barycentrics in [-slack, 1 + 2 slack]): n . (P - B) is affine in B, so positive at the widened
// triangle's three vertices means positive everywhere on it, and every projection's one-sided test
// would drop P; the forward phase then skips the solve. The margin keeps float32 rounding of the
// later test from ever keeping a point skipped here.
bool c3rc_faces_away(C3RC cam, vec3 P, vec3 n, float slack)
{
  vec3 sum = cam.v1 + cam.v2 + cam.v3;
  float k = 1.0 + 3.0 * slack;
  vec3 x1 = P - (k * cam.v1 - slack * sum), x2 = P - (k * cam.v2 - slack * sum), x3 = P - (k * cam.v3 - slack * sum);
  float reach = max(max(length(x1), length(x2)), length(x3)) * length(n);
  return min(min(dot(n, x1), dot(n, x2)), dot(n, x3)) > 1.0e-4 * reach;
}

// Valid projection number `want` (0-based, in ascending t): whether it exists, its t and barycentrics.
bool c3rc_project(C3RC cam, vec3 P, int want, out float t_out, out vec3 bary_out)
{
  vec3 t3, b0, b1, b2;
  int n = c3rc_project_all(cam, P, want + 1, 0.0, t3, b0, b1, b2);
  t_out = want == 0 ? t3.x : (want == 1 ? t3.y : t3.z);
  bary_out = want == 0 ? b0 : (want == 1 ? b1 : b2);
  return want < n;
}

// Planar mirror: the exact pinhole at the mirrored eye (closed form, no cubic).
bool c3rc_planar_project(C3RC cam, vec3 P, vec3 eye, float slack, out vec3 abc)
{
  vec3 n = cross(cam.v2 - cam.v1, cam.v3 - cam.v1);
  float ln = length(n);
  n /= ln;
  float he = dot(eye - cam.v1, n), hp = dot(P - cam.v1, n);
  abc = vec3(0.0);
  if (!(he > 0.0) || hp < 0.0) {
    return false;  // eye behind the mirror, or the point behind it
  }
  vec3 mirrored = eye - 2.0 * he * n;
  vec3 X = mirrored + (P - mirrored) * (he / (he + hp));  // where the segment crosses the plane
  abc = vec3(dot(cross(cam.v2 - X, cam.v3 - X), n), dot(cross(cam.v3 - X, cam.v1 - X), n),
             dot(cross(cam.v1 - X, cam.v2 - X), n)) / ln;
  return c3rc_inside(abc, slack);
}

bool c3rc_planar_project(C3RC cam, vec3 P, vec3 eye, out vec3 abc)
{
  return c3rc_planar_project(cam, P, eye, 0.0, abc);
}
