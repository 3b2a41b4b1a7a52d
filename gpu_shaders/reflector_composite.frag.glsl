// The reflector's pixels: reflected points where the forward phase put one, small sampling gaps filled
// from their neighbours, the environment and the lamps' highlights elsewhere (a rough mirror's lamps
// through Cycles' GGX lobe, over the reflections too), weighted by the
// reflector's Fresnel as Cycles' Principled BSDF at roughness 0: a metal's Schlick curve from its base
// colour (Cycles' F82 model with a white tint), a dielectric's exact Fresnel of its IOR over a diffuse
// layer of its base colour lit by the world and the lamps (with their shadows), mixed by metallic.
//
// Compiled per frame's needs (gpu_shaders.composite_name): C3RC_OUTPUT 0 linear, 1 sRGB, 2 the view
// table; C3RC_ENV_IMAGE the world's image, else its colour; C3RC_DIELECTRIC a non-metallic layer;
// C3RC_HOLE_FILL the vertex path's gap filling; C3RC_ROUGH a rough mirror's lamp lobes. Why not
// uniforms: llvmpipe runs both sides of a branch, so each pixel paid for the view table, the image and
// the dielectric layer whether used or not (the bench's composite about 8 -> 4 ms).

// Unpolarised Fresnel reflectance of a dielectric of relative index eta at incidence cosine c.
float fresnel_dielectric(float c, float eta)
{
  float g2 = eta * eta - 1.0 + c * c;
  if (g2 < 0.0) {
    return 1.0;  // total internal reflection
  }
  float g = sqrt(g2);
  float a = (g - c) / (g + c), b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
  return 0.5 * a * a * (1.0 + b * b);
}

// Lamp i on a mirror of GGX alpha ``alpha`` at X (unit normal n, unit v towards the eye): Cycles'
// GGX lobe, its Fresnel left to the caller (as the environment's), alpha widened by the lamp's
// angular radius (Karis' sphere lights), the lamp shadowed through the atlas. ``share``: how much of
// the lamp the lobe shows, 0 where the lobe (about 2 alpha wide around R) is narrower than the sharp
// highlight's disc or the pixel (``pixel``, an angle), 1 from four times that; the sharp highlight
// shows the rest (a mirror of roughness 0.02 keeps them at the examples' sizes: renderer.rough_lobes).
#if C3RC_ROUGH
vec3 rough_lamp(int i, vec3 X, vec3 n, vec3 v, float alpha, float pixel, int tiles, out float share)
{
  float rho = c3rc_lamp_radius(i, X);
  share = clamp((2.0 * alpha / max(max(rho, 0.75 * pixel), 1.0e-12) - 1.0) / 3.0, 0.0, 1.0);
  if (share == 0.0) {
    return vec3(0.0);
  }
  vec3 e = c3rc_lamp(i, X, n);
  if (tiles > 0 && any(greaterThan(e, vec3(0.0)))) {
    e *= c3rc_lamp_visibility(i, X - surface.origin.xyz, n, int(surface.params.z), tiles);
  }
  return c3rc_ggx(n, v, c3rc_lamp_dir(i, X), sqrt(min(alpha + 0.5 * rho, 1.0)), vec3(1.0)) * e;
}
#endif

void main()
{
  ivec2 px = ivec2(gl_FragCoord.xy);
  vec4 r = texelFetch(reflection_tex, px, 0);
#if C3RC_HOLE_FILL
  int radius = int(surface.params.x);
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
#endif
  // The smooth normal on the viewer's side of the triangle (as the construction rays turn it), tilted
  // as Cycles tilts it where its mirror would point into the triangle (c3rc_valid.glsl).
  vec3 view = normalize(v_world - surface.eye.xyz);
  vec3 ng = normalize(cross(dFdx(v_world), dFdy(v_world)));
  ng = dot(ng, view) > 0.0 ? -ng : ng;
  vec3 n = normalize(v_normal);
  n = valid_reflection_normal(ng, -view, dot(n, ng) < 0.0 ? -n : n);
  vec3 R = reflect(view, n);
  float sigma = 0.5 * max(length(dFdx(R)), length(dFdy(R)));  // the pixel's cone of reflected rays
  vec3 color;
  if (r.a > 0.0) {
    color = r.rgb;
  }
  else {
#if C3RC_ENV_IMAGE
    color = c3rc_environment_image(R);
#else
    color = surface.env_color.rgb;
#endif
  }
#if C3RC_ROUGH
  float alpha = surface.params.y * surface.params.y;  // Cycles' GGX alpha: roughness squared
  int tiles = int(surface.origin.w + 0.5);
#endif
  for (int i = 0; i < int(surface.params.z); i++) {
    float share = 0.0;
    vec3 lobe = vec3(0.0);
#if C3RC_ROUGH
    lobe = rough_lamp(i, v_world, n, -view, alpha, 2.0 * sigma, tiles, share);
#endif
    if (r.a == 0.0 && share < 1.0) {  // the lamp along R, where no reflected point hides it
      color += (1.0 - share) * c3rc_lamp_highlight(i, v_world, R, sigma);
    }
    color += share * lobe;
  }
  float c = clamp(abs(dot(view, n)), 0.0, 1.0);  // either side of a two-sided mirror
  float m = clamp(surface.tint.w, 0.0, 1.0);
  vec3 metal = surface.tint.rgb + (1.0 - surface.tint.rgb) * pow(1.0 - c, 5.0);
  vec3 result = m * metal * color;
#if C3RC_DIELECTRIC
  if (m < 1.0) {
    float f = fresnel_dielectric(c, max(surface.eye.w, 1.0 + 1.0e-4));
    vec3 nd = dot(view, n) > 0.0 ? -n : n;  // the lit side faces the eye
    // Lit as the reflected points are: the world's irradiance, each lamp through the shadow atlas
    // (frame-relative coordinates, as the forward phase drew it).
    vec3 P = v_world - surface.origin.xyz;
    int n_lights = int(surface.params.z), tiles = int(surface.origin.w + 0.5);
    vec3 lamps = vec3(0.0);
    for (int i = 0; i < n_lights; i++) {
      vec3 e = c3rc_lamp(i, v_world, nd);
      if (tiles > 0 && any(greaterThan(e, vec3(0.0)))) {
        e *= c3rc_lamp_visibility(i, P, nd, n_lights, tiles);
      }
      lamps += e;
    }
    vec3 light = C3RC_SH_LIGHT(surface, nd) + lamps / 3.14159265;  // E / pi
    result += (1.0 - m) * (f * color + (1.0 - f) * surface.tint.rgb * light);
  }
#endif
  fragColor = vec4(c3rc_display(result), 1.0);
}
