// The backdrop's pixels: a diffuse surface's base colour (its corners' colours, or with C3RC_TEXTURED
// its image texture, read bilinearly and wrapping as core/sampling.py reads it for the points) shaded
// as a reflected point is (c3rc_shade: Cycles' diffuse under the world, every lamp through the shadow
// atlas, the material's specular layer, its emission), seen from the eye, on the side it sees.

#if C3RC_TEXTURED
vec4 texture_color(vec2 uv)
{
  ivec2 size = textureSize(base_tex, 0);
  vec2 x = uv * vec2(size) - 0.5;
  vec2 x0 = floor(x), f = x - x0;
  ivec2 i0 = ((ivec2(x0) % size) + size) % size, i1 = (i0 + 1) % size;
  return mix(mix(texelFetch(base_tex, i0, 0), texelFetch(base_tex, ivec2(i1.x, i0.y), 0), f.x),
             mix(texelFetch(base_tex, ivec2(i0.x, i1.y), 0), texelFetch(base_tex, i1, 0), f.x), f.y);
}
#endif

void main()
{
  vec3 V = normalize(frame.eye.xyz - v_pos);
  vec3 n = normalize(v_normal);
  n = dot(n, V) < 0.0 ? -n : n;
#if C3RC_TEXTURED
  vec3 base = texture_color(v_uv).rgb;
#else
  vec3 base = v_color.rgb;
#endif
  vec3 color = c3rc_shade(base, n, v_pos, V, gloss) + emission.rgb;
  fragColor = vec4(c3rc_display(color), 1.0);
}
