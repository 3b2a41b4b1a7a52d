// Display values, shared by the composite and the backdrop: sRGB, or the scene's view transform
// through its table (view_lut_tex; the range macros come with ShaderSpec.view_lut).

vec3 linear_to_srgb(vec3 c)
{
  c = max(c, vec3(0.0));
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, vec3(greaterThan(c, vec3(0.0031308))));
}

// Display values of scene-linear c through the scene's view transform, a table (core/view_lut.py:
// log2 grid, row g, column b * S + r) read trilinearly; below the grid, a ramp to black.
vec3 view_transform(vec3 c)
{
  int S = textureSize(view_lut_tex, 0).y;
  vec3 x = max(c, vec3(0.0));
  float lo = exp2(C3RC_LUT_LOG2_MIN);
  vec3 u = clamp((log2(max(x, vec3(lo))) - C3RC_LUT_LOG2_MIN) / (C3RC_LUT_LOG2_MAX - C3RC_LUT_LOG2_MIN), 0.0, 1.0);
  u *= float(S - 1);
  ivec3 i0 = clamp(ivec3(floor(u)), ivec3(0), ivec3(S - 2));
  vec3 f = u - vec3(i0);
  vec3 result = vec3(0.0);
  for (int k = 0; k < 8; k++) {
    ivec3 d = ivec3(k & 1, (k >> 1) & 1, k >> 2);  // (r, g, b) corner
    vec3 w = mix(1.0 - f, f, vec3(d));
    ivec2 at = ivec2((i0.z + d.z) * S + i0.x + d.x, i0.y + d.y);
    result += w.x * w.y * w.z * texelFetch(view_lut_tex, at, 0).rgb;
  }
  return mix(result * clamp(x / lo, 0.0, 1.0), result, step(vec3(lo), x));
}

// Scene-linear c as the variant writes it (C3RC_OUTPUT: 0 linear, 1 sRGB, 2 the scene's view table).
vec3 c3rc_display(vec3 c)
{
#if C3RC_OUTPUT == 2
  return view_transform(c);
#elif C3RC_OUTPUT == 1
  return linear_to_srgb(c);
#else
  return c;
#endif
}
