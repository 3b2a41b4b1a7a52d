// Shading of a reflected point, shared by both forward paths: Cycles' diffuse without shadows, under
// the frame's sun (light_dir, light_color = strength / pi x colour), the lamps of lights_tex and the
// world (a uniform colour, or an image's irradiance in spherical harmonics). The lamp formulas are addon/core/lights.py's, checked against Cycles
// (tests/test_lights.py). frame.shade == 0 keeps the points' own colours.

// The world's diffuse light at normal n (unit): E(n) / pi from its nine SH terms (core/irradiance.py).
vec3 c3rc_world_light(vec3 n)
{
  vec3 e = frame.sh0.rgb * 0.282095;
  e += 0.488603 * (frame.sh1.rgb * n.y + frame.sh2.rgb * n.z + frame.sh3.rgb * n.x);
  e += 1.092548 * (frame.sh4.rgb * n.x * n.y + frame.sh5.rgb * n.y * n.z + frame.sh7.rgb * n.x * n.z);
  e += frame.sh6.rgb * 0.315392 * (3.0 * n.z * n.z - 1.0) + frame.sh8.rgb * 0.546274 * (n.x * n.x - n.y * n.y);
  return max(e, vec3(0.0));
}

// How much of the shadow-casting sun reaches P (normal n): a 3 x 3 percentage-closer lookup in its
// depth map (core/shadows.py), after a small step along the normal against self-shadowing.
float c3rc_sun_visibility(vec3 P, vec3 n)
{
  vec4 c = frame.shadow_proj * vec4(P + n * frame.shadow_offset, 1.0);
  vec2 uv = c.xy * 0.5 + 0.5;
  if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) {
    return 1.0;  // outside every caster's bounds
  }
  float depth = c.z * 0.5 + 0.5 - frame.shadow_bias;
  float lit = 0.0;
  for (int dy = -1; dy <= 1; dy++) {
    for (int dx = -1; dx <= 1; dx++) {
      lit += depth <= textureLod(shadow_tex, uv + vec2(dx, dy) * frame.shadow_texel, 0.0).r ? 1.0 : 0.0;
    }
  }
  return lit / 9.0;
}

vec3 c3rc_shade(vec3 albedo, vec3 n, vec3 P)
{
  if (frame.shade == 1) {
    vec3 nn = normalize(n);
    vec3 radiance = c3rc_world_light(nn) + frame.light_color.rgb * max(dot(nn, frame.light_dir.xyz), 0.0);
    vec3 lamps = vec3(0.0);
    for (int i = 0; i < frame.n_lights; i++) {
      vec3 e = c3rc_lamp(i, P, nn);
      if (i == frame.shadow_lamp && any(greaterThan(e, vec3(0.0)))) {
        e *= c3rc_sun_visibility(P, nn);
      }
      lamps += e;
    }
    return albedo * (radiance + lamps / C3RC_PI);
  }
  return albedo;
}
