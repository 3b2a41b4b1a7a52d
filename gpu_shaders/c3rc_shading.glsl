// Shading of a reflected point, shared by both forward paths: Cycles' diffuse under the frame's sun
// (light_dir, light_color = strength / pi x colour), the lamps of lights_tex, each shadowed through the
// shadow atlas, and the world (a uniform colour, or an image's irradiance in spherical harmonics), under
// a GGX layer; the shadows, the world's SH and the GGX lobe from c3rc_light_terms.glsl. The lamp
// formulas are addon/core/lights.py's, checked against Cycles (tests/test_lights.py).
// frame.shade == 0 keeps the points' own colours.

// The world's diffuse light at normal n (unit): E(n) / pi from the frame's nine SH terms.
vec3 c3rc_world_light(vec3 n)
{
  return C3RC_SH_LIGHT(frame, n);
}

// The Principled BSDF's specular layer (addon/core/specular.py is the reference): directional albedo
// E = F0 x scale + bias of GGX at this roughness, read bilinearly from brdf_tex (core.specular's
// albedo_table: a row per roughness from C3RC_MIN_ROUGHNESS to 1, n.v from 0 to 1 across).
#define C3RC_MIN_ROUGHNESS 0.05  // core.specular.MIN_ROUGHNESS
vec2 c3rc_env_brdf(float roughness, float nv)
{
  ivec2 size = textureSize(brdf_tex, 0);
  float x = (clamp(roughness, C3RC_MIN_ROUGHNESS, 1.0) - C3RC_MIN_ROUGHNESS) / (1.0 - C3RC_MIN_ROUGHNESS);
  vec2 at = vec2(clamp(nv, 0.0, 1.0) * float(size.x - 1), x * float(size.y - 1));
  ivec2 i0 = min(ivec2(floor(at)), size - 2);
  vec2 f = at - vec2(i0);
  vec2 e00 = texelFetch(brdf_tex, i0, 0).xy, e10 = texelFetch(brdf_tex, i0 + ivec2(1, 0), 0).xy;
  vec2 e01 = texelFetch(brdf_tex, i0 + ivec2(0, 1), 0).xy, e11 = texelFetch(brdf_tex, i0 + ivec2(1, 1), 0).xy;
  return mix(mix(e00, e10, f.x), mix(e01, e11, f.x), f.y);
}

// A reflected point's colour, seen from V (unit, towards the mirror point that shows it). gloss:
// (roughness, dielectric F0, metallic, 1 with a specular layer / 0 diffuse only), per source.
vec3 c3rc_shade(vec3 albedo, vec3 n, vec3 P, vec3 V, vec4 gloss)
{
  if (frame.shade != 1) {
    return albedo;
  }
  vec3 nn = normalize(n);
  bool layer = gloss.w > 0.5;
  float rough = max(gloss.x, C3RC_MIN_ROUGHNESS);  // sharper: sub-pixel highlights points cannot resolve
  vec3 f0 = mix(vec3(gloss.y), albedo, gloss.z);
  vec3 radiance = c3rc_world_light(nn) + frame.light_color.rgb * max(dot(nn, frame.light_dir.xyz), 0.0);
  vec3 lamps = vec3(0.0), spec = vec3(0.0);
  if (layer) {
    spec += c3rc_ggx(nn, V, frame.light_dir.xyz, rough, f0) * C3RC_PI * frame.light_color.rgb *
            max(dot(nn, frame.light_dir.xyz), 0.0);
  }
  for (int i = 0; i < frame.n_lights; i++) {
    vec3 e = c3rc_lamp(i, P, nn);
    if (frame.shadow_tiles > 0 && any(greaterThan(e, vec3(0.0)))) {
      e *= c3rc_lamp_visibility(i, P, nn, frame.n_lights, frame.shadow_tiles);
    }
    lamps += e;
    if (layer && any(greaterThan(e, vec3(0.0)))) {
      spec += c3rc_ggx(nn, V, c3rc_lamp_dir(i, P), rough, f0) * e;
    }
  }
  vec3 diffuse = albedo * (radiance + lamps / C3RC_PI);
  if (!layer) {
    return diffuse;
  }
  vec2 ab = c3rc_env_brdf(rough, clamp(dot(nn, V), 1.0e-4, 1.0));
  spec += (f0 * ab.x + ab.y) * c3rc_world_light(reflect(-V, nn));
  return diffuse * (1.0 - gloss.z) * (1.0 - (gloss.y * ab.x + ab.y)) + spec;
}
