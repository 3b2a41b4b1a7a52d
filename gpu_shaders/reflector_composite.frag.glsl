// The reflector's pixels: reflected points where the forward phase put one, small sampling gaps filled
// from their neighbours, the environment and the lamps' highlights elsewhere, all tinted by the
// reflector's metallic colour.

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

// What a perfect mirror shows of lamp i along the reflected ray X + s R: a sun as a disc of its angle,
// a point or spot lamp as a sphere of its radius, an area lamp as the disc of its solid angle (lamp
// table: core.lights.pack_lights). A source smaller than the pixel's cone of reflected directions
// (half angle sigma) spreads over that cone with the same energy, as a pixel filter would.
vec3 lamp_highlight(int i, vec3 X, vec3 R, float sigma)
{
  vec4 a = texelFetch(lights_tex, ivec2(0, i), 0), b = texelFetch(lights_tex, ivec2(1, i), 0);
  vec4 c = texelFetch(lights_tex, ivec2(2, i), 0), d = texelFetch(lights_tex, ivec2(3, i), 0);
  int kind = int(a.w + 0.5);
  vec3 toward;
  float rho, power;  // angular radius; radiance x solid angle (the irradiance it gives facing it)
  if (kind == 0) {
    toward = -b.xyz;
    rho = 0.5 * d.y;
    power = 1.0;  // a sun's strength is its irradiance
  }
  else {
    vec3 to = a.xyz - X;
    float dist2 = max(dot(to, to), 1.0e-30);
    toward = to * inversesqrt(dist2);
    if (kind == 3) {
      float cos_l = dot(-toward, b.xyz);
      if (!(cos_l > 0.0)) {
        return vec3(0.0);  // area lamps shine one way
      }
      float area = 4.0 * length(d.xyz) * d.w;
      float omega = area * cos_l / dist2;
      rho = sqrt(omega / 3.14159265);
      power = omega / (3.14159265 * max(area, 1.0e-30));  // radiance P / (pi A)
    }
    else {
      if (!(d.x > 0.0)) {
        return vec3(0.0);  // a point lamp of radius 0 is invisible to rays, as in Cycles
      }
      rho = asin(min(d.x * inversesqrt(dist2), 1.0));
      power = 1.0 / (4.0 * 3.14159265 * dist2);  // intensity P / (4 pi) over the squared distance
      if (kind == 2) {
        float cos_a = dot(-toward, b.xyz);
        float x = c.w > 0.0 ? clamp((cos_a - b.w) / c.w, 0.0, 1.0) : (cos_a > b.w ? 1.0 : 0.0);
        power *= x * x * (3.0 - 2.0 * x);
      }
    }
  }
  float r_eff = max(rho, sigma);
  if (!(dot(R, toward) > cos(r_eff))) {
    return vec3(0.0);
  }
  float omega_eff = 2.0 * 3.14159265 * (1.0 - cos(r_eff));
  return c.rgb * power / max(omega_eff, 1.0e-30);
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
    vec3 R = reflect(view, normalize(v_normal));
    color = environment(R);
    float sigma = 0.5 * max(length(dFdx(R)), length(dFdy(R)));  // the pixel's cone of reflected rays
    for (int i = 0; i < int(params.z); i++) {
      color += lamp_highlight(i, v_world, R, sigma);
    }
  }
  color *= tint.rgb;
  if (params.y > 0.5) {
    color = linear_to_srgb(color);
  }
  fragColor = vec4(color, 1.0);
}
