// What a perfect mirror shows along a reflected ray, shared by the composite (the first bounce) and
// the forward phase (the mirror's own points, one bounce further): the world and the lamps.
// Needs the samplers env_tex and lights_tex.

// The world image along unit direction dir: equirectangular as Cycles maps it, +x at the centre
// column, +z at the top row (the image is uploaded bottom row first, as Blender stores pixels).
vec3 c3rc_environment_image(vec3 dir)
{
  float u = fract(0.5 - atan(dir.y, dir.x) / (2.0 * 3.14159265));
  float v = 1.0 - acos(clamp(dir.z, -1.0, 1.0)) / 3.14159265;
  return textureLod(env_tex, vec2(u, v), 0.0).rgb;
}

// The world along dir: its uniform colour, or (env_color.w > 0.5) its image.
vec3 c3rc_environment(vec3 dir, vec4 env_color)
{
  if (env_color.w < 0.5) {
    return env_color.rgb;
  }
  return c3rc_environment_image(dir);
}

// What a perfect mirror shows of lamp i along the reflected ray X + s R: a sun as a disc of its angle,
// a point or spot lamp as a sphere of its radius, an area lamp as the disc of its solid angle (lamp
// table: core.lights.pack_lights). sigma is half the pixel's angle of reflected directions.
vec3 c3rc_lamp_highlight(int i, vec3 X, vec3 R, float sigma)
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
  float p = 2.0 * sigma;  // the pixel's angle
  if (rho >= 0.75 * p) {  // resolved: a disc of uniform radiance
    if (!(dot(R, toward) > cos(rho))) {
      return vec3(0.0);
    }
    return c.rgb * power / max(2.0 * 3.14159265 * (1.0 - cos(rho)), 1.0e-30);
  }
  // Smaller than Cycles' pixel filter (Blackman-Harris, 1.5 px wide): the lamp's energy spread over
  // the pixels by that filter, as Cycles' samples spread it (radial profile, normalised to 1 over its
  // 0.75 px radius), so a bright point lamp or sun shows as large a spot as Cycles shows.
  float x = 2.0 * asin(min(0.5 * length(R - toward), 1.0)) / max(p, 1.0e-12);  // pixels from its image
  if (x >= 0.75) {
    return vec3(0.0);
  }
  float u = 2.0 * 3.14159265 * x / 1.5;
  float w = 0.35875 + 0.48829 * cos(u) + 0.14128 * cos(2.0 * u) + 0.01168 * cos(3.0 * u);
  return c.rgb * power * w / (0.2833222 * p * p);
}

// A reflector's own point P seen in a mirror (self-reflection) along the unit direction D, from the
// mirror towards P: what it reflects one bounce further, the world and the lamps, weighted by a
// metal's Fresnel (Schlick from its tint, as the composite's). The lamps spread over a fixed cone
// (half angle C3RC_MIRROR_POINT_SIGMA): a point has no pixel footprint.
#define C3RC_MIRROR_POINT_SIGMA 0.01

// A metal's Fresnel (Schlick from its tint) for the unit direction D meeting unit normal n.
vec3 c3rc_metal_fresnel(vec3 tint, vec3 D, vec3 n)
{
  return tint + (1.0 - tint) * pow(1.0 - min(abs(dot(D, n)), 1.0), 5.0);
}

vec3 c3rc_mirror_point(vec3 tint, vec3 n, vec3 D, vec3 P, vec4 env_color, int n_lamps)
{
  vec3 nn = normalize(n);
  vec3 R = reflect(D, nn);  // either side of a two-sided mirror reflects alike
  vec3 c = c3rc_environment(R, env_color);
  for (int i = 0; i < n_lamps; i++) {
    c += c3rc_lamp_highlight(i, P, R, C3RC_MIRROR_POINT_SIGMA);
  }
  return c3rc_metal_fresnel(tint, D, nn) * c;
}
