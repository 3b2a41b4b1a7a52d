// Cycles' diffuse irradiance from the lamps of lights_tex, shared by the forward phase (the reflected
// points) and the composite (the diffuse layer of a non-metallic reflector). The formulas are
// addon/core/lights.py's, checked against Cycles (tests/test_lights.py).
#define C3RC_PI 3.14159265

// Irradiance from lamp i at P (normal n), colour-weighted; texel layout: core.lights.pack_lights.
vec3 c3rc_lamp(int i, vec3 P, vec3 n)
{
  vec4 a = texelFetch(lights_tex, ivec2(0, i), 0), b = texelFetch(lights_tex, ivec2(1, i), 0);
  vec4 c = texelFetch(lights_tex, ivec2(2, i), 0), d = texelFetch(lights_tex, ivec2(3, i), 0);
  int kind = int(a.w + 0.5);
  if (kind == 0) {  // sun: strength x cos
    return c.rgb * max(dot(n, -b.xyz), 0.0);
  }
  if (kind == 3) {  // area: Lambert's polygon formula, a one-sided emitter of radiance P / (pi A)
    if (!(dot(P - a.xyz, b.xyz) > 0.0)) {
      return vec3(0.0);
    }
    vec3 u = d.xyz, v = normalize(cross(-b.xyz, u)) * d.w;
    vec3 q[4] = vec3[4](a.xyz - u + v, a.xyz + u + v, a.xyz + u - v, a.xyz - u - v);
    float e = 0.0;
    for (int k = 0; k < 4; k++) {
      vec3 v0 = normalize(q[k] - P), v1 = normalize(q[(k + 1) & 3] - P);
      vec3 cr = cross(v0, v1);
      float len = length(cr);
      if (len > 0.0) {
        e += acos(clamp(dot(v0, v1), -1.0, 1.0)) * dot(cr / len, n);
      }
    }
    return c.rgb / (C3RC_PI * max(4.0 * length(u) * d.w, 1.0e-30)) * abs(0.5 * e);
  }
  // point and spot: intensity P / (4 pi), Cycles' soft falloff 1 / (d^2 + r^2)
  vec3 to = a.xyz - P;
  float d2 = dot(to, to);
  vec3 w = to * inversesqrt(max(d2, 1.0e-30));
  float e = max(dot(w, n), 0.0) / (4.0 * C3RC_PI) / (d2 + d.x * d.x);
  if (kind == 2) {
    float cos_a = dot(-w, b.xyz);
    if (c.w > 0.0) {
      float x = clamp((cos_a - b.w) / c.w, 0.0, 1.0);
      e *= x * x * (3.0 - 2.0 * x);
    }
    else if (!(cos_a > b.w)) {
      e = 0.0;
    }
  }
  return c.rgb * e;
}

