// Light terms shared by the forward phase's points (c3rc_shading.glsl, the frame's block) and the
// composite (reflector_composite, the surface block: a non-metallic layer, a rough mirror's lamps): the
// world's SH irradiance, the lamps' shadow atlas, the GGX lobe. Both blocks carry sh0..sh8; both draw
// with the same atlas. After c3rc_lamps.glsl.

// E(n) / pi at unit normal n from the nine SH terms sh0..sh8 of uniform block B (core/irradiance.py).
#define C3RC_SH_LIGHT(B, n) \
  max(B.sh0.rgb * 0.282095 + 0.488603 * (B.sh1.rgb * (n).y + B.sh2.rgb * (n).z + B.sh3.rgb * (n).x) + \
      1.092548 * (B.sh4.rgb * (n).x * (n).y + B.sh5.rgb * (n).y * (n).z + B.sh7.rgb * (n).x * (n).z) + \
      B.sh6.rgb * 0.315392 * (3.0 * (n).z * (n).z - 1.0) + B.sh8.rgb * 0.546274 * ((n).x * (n).x - (n).y * (n).y), \
      vec3(0.0))

// How much of lamp i reaches P (normal n), both in the atlas' frame-relative coordinates: a 3 x 3
// percentage-closer lookup in the tile of the shadow atlas (core/shadows.py: table shadow_tab, whose
// first n_lights rows are the lamps', atlas shadow_tex of ``tiles`` tiles) whose view holds P, after a
// step of 1.5 texels along the normal against self-shadowing. 1 for a lamp without tiles.
float c3rc_lamp_visibility(int i, vec3 P, vec3 n, int n_lights, int tiles)
{
  vec4 lamp = texelFetch(shadow_tab, ivec2(0, i), 0);
  int first = int(lamp.x + 0.5), count = int(lamp.y + 0.5);
  if (count == 0) {
    return 1.0;
  }
  // A lamp's tiles share its position (or light direction) and texel size, so the step too.
  vec4 where = texelFetch(shadow_tab, ivec2(4, n_lights + first), 0);  // position or direction, kind
  vec4 size = texelFetch(shadow_tab, ivec2(5, n_lights + first), 0);  // texel, orthographic depth range
  bool persp = where.w > 0.5;
  float step_world = 1.5 * size.x * (persp ? distance(P, where.xyz) : 1.0);
  vec3 Q = P + n * step_world;
  // The tile that holds Q, picked, not searched: a search ran, on a software driver, as many tiles as
  // the slowest lane of a vector tried (a point lamp's cube cost a 256 px dielectric sheet 25 ms).
  int tile = first;
  if (count == 6) {
    // A cube, faces in core/shadows.py's CUBE order (+x, -x, +y, -y, +z, -z): the face Q's dominant
    // axis from the lamp points through holds it (the faces span a little over 90 degrees).
    vec3 q = Q - where.xyz, a = abs(q);
    int axis = a.x >= a.y && a.x >= a.z ? 0 : (a.y >= a.z ? 1 : 2);
    tile += 2 * axis + (q[axis] < 0.0 ? 1 : 0);
  }
  int row = n_lights + tile;
  mat4 m = mat4(texelFetch(shadow_tab, ivec2(0, row), 0), texelFetch(shadow_tab, ivec2(1, row), 0),
                texelFetch(shadow_tab, ivec2(2, row), 0), texelFetch(shadow_tab, ivec2(3, row), 0));
  vec4 c = m * vec4(Q, 1.0);
  vec3 ndc = c.xyz / c.w;
  if (!(c.w > 0.0) || any(greaterThan(abs(ndc.xy), vec2(1.0)))) {
    return 1.0;  // outside its tile: no caster there
  }
  float depth = persp ? distance(Q, where.xyz) - step_world : ndc.z * 0.5 + 0.5 - step_world / size.y;
  vec2 uv = clamp(ndc.xy * 0.5 + 0.5, vec2(0.0), vec2(1.0));
  float tile_px = float(textureSize(shadow_tex, 0).y);  // the atlas is one tile high
  float lit = 0.0;
  for (int dy = -1; dy <= 1; dy++) {
    for (int dx = -1; dx <= 1; dx++) {
      vec2 at = clamp(uv + vec2(dx, dy) / tile_px, vec2(0.0), vec2(1.0));
      lit += depth <= textureLod(shadow_tex, vec2((float(tile) + at.x) / float(tiles), at.y), 0.0).r ? 1.0 : 0.0;
    }
  }
  return lit / 9.0;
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

// The lamp's angular radius seen from X (a sun's half angle; a sphere lamp's; an area lamp's disc of
// the same solid angle): what widens a rough mirror's lobe (Karis' sphere-light roughness).
float c3rc_lamp_radius(int i, vec3 X)
{
  vec4 a = texelFetch(lights_tex, ivec2(0, i), 0), b = texelFetch(lights_tex, ivec2(1, i), 0);
  vec4 d = texelFetch(lights_tex, ivec2(3, i), 0);
  int kind = int(a.w + 0.5);
  if (kind == 0) {
    return 0.5 * d.y;
  }
  vec3 to = a.xyz - X;
  float dist2 = max(dot(to, to), 1.0e-30);
  if (kind == 3) {
    float omega = 4.0 * length(d.xyz) * d.w * abs(dot(to, b.xyz)) * inversesqrt(dist2) / dist2;
    return sqrt(omega / C3RC_PI);
  }
  return asin(min(d.x * inversesqrt(dist2), 1.0));
}
