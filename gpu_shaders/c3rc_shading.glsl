// Shading of a reflected point, shared by both forward paths: Cycles' diffuse under the frame's sun
// (light_dir, light_color = strength / pi x colour), the lamps of lights_tex, each shadowed through the
// shadow atlas, and the world (a uniform colour, or an image's irradiance in spherical harmonics). The
// lamp formulas are addon/core/lights.py's, checked against Cycles (tests/test_lights.py).
// frame.shade == 0 keeps the points' own colours.

// The world's diffuse light at normal n (unit): E(n) / pi from its nine SH terms (core/irradiance.py).
vec3 c3rc_world_light(vec3 n)
{
  vec3 e = frame.sh0.rgb * 0.282095;
  e += 0.488603 * (frame.sh1.rgb * n.y + frame.sh2.rgb * n.z + frame.sh3.rgb * n.x);
  e += 1.092548 * (frame.sh4.rgb * n.x * n.y + frame.sh5.rgb * n.y * n.z + frame.sh7.rgb * n.x * n.z);
  e += frame.sh6.rgb * 0.315392 * (3.0 * n.z * n.z - 1.0) + frame.sh8.rgb * 0.546274 * (n.x * n.x - n.y * n.y);
  return max(e, vec3(0.0));
}

// How much of lamp i reaches P (normal n): a 3 x 3 percentage-closer lookup in the tile of the shadow
// atlas (core/shadows.py: table shadow_tab, atlas shadow_tex) whose view holds P, after a step of 1.5
// texels along the normal against self-shadowing. 1 for a lamp without tiles.
float c3rc_lamp_visibility(int i, vec3 P, vec3 n)
{
  vec4 lamp = texelFetch(shadow_tab, ivec2(0, i), 0);
  int first = int(lamp.x + 0.5), count = int(lamp.y + 0.5);
  // The tile whose view holds P, then one lookup there: on a software driver a lookup inside the loop
  // would run for every tile the lanes of a vector try.
  int tile = -1;
  float depth = 0.0;
  vec2 uv = vec2(0.0);
  for (int k = first; k < first + count && tile < 0; k++) {
    int row = frame.n_lights + k;
    mat4 m = mat4(texelFetch(shadow_tab, ivec2(0, row), 0), texelFetch(shadow_tab, ivec2(1, row), 0),
                  texelFetch(shadow_tab, ivec2(2, row), 0), texelFetch(shadow_tab, ivec2(3, row), 0));
    vec4 where = texelFetch(shadow_tab, ivec2(4, row), 0);  // lamp position or light direction, kind
    vec4 size = texelFetch(shadow_tab, ivec2(5, row), 0);  // texel, orthographic depth range
    bool persp = where.w > 0.5;
    float step_world = 1.5 * size.x * (persp ? distance(P, where.xyz) : 1.0);
    vec3 Q = P + n * step_world;
    vec4 c = m * vec4(Q, 1.0);
    if (!(c.w > 0.0)) {
      continue;
    }
    vec3 ndc = c.xyz / c.w;
    if (any(greaterThan(abs(ndc.xy), vec2(1.0)))) {
      continue;  // another tile (a cube's other face) holds it
    }
    depth = persp ? distance(Q, where.xyz) - step_world : ndc.z * 0.5 + 0.5 - step_world / size.y;
    uv = clamp(ndc.xy * 0.5 + 0.5, vec2(0.0), vec2(1.0));
    tile = k;
  }
  if (tile < 0) {
    return 1.0;  // outside every tile: no caster there
  }
  float tile_px = float(textureSize(shadow_tex, 0).y);  // the atlas is one tile high
  float lit = 0.0;
  for (int dy = -1; dy <= 1; dy++) {
    for (int dx = -1; dx <= 1; dx++) {
      vec2 at = clamp(uv + vec2(dx, dy) / tile_px, vec2(0.0), vec2(1.0));
      lit += depth <= textureLod(shadow_tex, vec2((float(tile) + at.x) / float(frame.shadow_tiles), at.y), 0.0).r ? 1.0 : 0.0;
    }
  }
  return lit / 9.0;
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

// GGX x height-correlated Smith visibility x Schlick's Fresnel: the layer's BRDF for unit n, v, l.
vec3 c3rc_ggx(vec3 n, vec3 v, vec3 l, float roughness, vec3 f0)
{
  float nl = dot(n, l);
  if (!(nl > 0.0)) {
    return vec3(0.0);
  }
  float a2 = pow(roughness, 4.0);
  vec3 h = normalize(v + l);
  float nh = clamp(dot(n, h), 0.0, 1.0), nv = clamp(dot(n, v), 1.0e-4, 1.0);
  float d = nh * nh * (a2 - 1.0) + 1.0;
  float vis = 0.5 / max(nl * sqrt(nv * nv * (1.0 - a2) + a2) + nv * sqrt(nl * nl * (1.0 - a2) + a2), 1.0e-12);
  float vh = clamp(dot(v, h), 0.0, 1.0);
  return a2 / (C3RC_PI * d * d) * vis * (f0 + (1.0 - f0) * pow(1.0 - vh, 5.0));
}

// The unit direction from P towards lamp i (a sun's: against its direction; an area lamp's: its centre).
vec3 c3rc_lamp_dir(int i, vec3 P)
{
  vec4 a = texelFetch(lights_tex, ivec2(0, i), 0), b = texelFetch(lights_tex, ivec2(1, i), 0);
  return int(a.w + 0.5) == 0 ? -b.xyz : normalize(a.xyz - P);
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
      e *= c3rc_lamp_visibility(i, P, nn);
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
