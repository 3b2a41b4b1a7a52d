// The reflector's pixels: reflected points where the forward phase put one, small sampling gaps filled
// from their neighbours, the environment elsewhere, all tinted by the reflector's metallic colour.

vec3 linear_to_srgb(vec3 c)
{
  c = max(c, vec3(0.0));
  return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, vec3(greaterThan(c, vec3(0.0031308))));
}

vec3 environment(vec3 dir)
{
  if (env_color.w < 0.5) {
    return env_color.rgb;
  }
  // Equirectangular world image as Cycles maps it: +x at the centre column, +z at the top row
  // (the image is uploaded bottom row first, as Blender stores pixels).
  float u = fract(0.5 - atan(dir.y, dir.x) / (2.0 * 3.14159265));
  float v = 1.0 - acos(clamp(dir.z, -1.0, 1.0)) / 3.14159265;
  return textureLod(env_tex, vec2(u, v), 0.0).rgb;
}

void main()
{
  ivec2 px = ivec2(gl_FragCoord.xy);
  vec4 r = texelFetch(reflection_tex, px, 0);
  int radius = int(params.x);
  if (r.a == 0.0 && radius > 0) {
    // Fill a pixel only when most of its neighbours hold points: gaps close, silhouettes do not grow.
    vec4 acc = vec4(0.0);
    int total = 0;
    ivec2 size = textureSize(reflection_tex, 0);
    for (int dy = -radius; dy <= radius; dy++) {
      for (int dx = -radius; dx <= radius; dx++) {
        ivec2 q = clamp(px + ivec2(dx, dy), ivec2(0), size - 1);
        acc += texelFetch(reflection_tex, q, 0);
        total++;
      }
    }
    if (acc.a * 2.0 > float(total - 1)) {
      r = vec4(acc.rgb / acc.a, 1.0);
    }
  }
  vec3 color;
  if (r.a > 0.0) {
    color = r.rgb;
  }
  else {
    vec3 view = normalize(v_world - eye.xyz);
    color = environment(reflect(view, normalize(v_normal)));
  }
  color *= tint.rgb;
  if (params.y > 0.5) {
    color = linear_to_srgb(color);
  }
  fragColor = vec4(color, 1.0);
}
