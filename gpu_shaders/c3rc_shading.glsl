// Shading of a reflected point, shared by both forward paths: Lambert under one sun plus a uniform
// world, what Cycles' diffuse gives without shadows (frame.shade == 0 keeps the points' colours).
vec3 c3rc_shade(vec3 albedo, vec3 n)
{
  if (frame.shade == 1) {
    float cos_l = max(dot(normalize(n), frame.light_dir.xyz), 0.0);
    return albedo * (frame.ambient.rgb + frame.light_color.rgb * cos_l);
  }
  return albedo;
}
