// Reading the forward phase's tables. Tables are laid out in rows of 2^shift texels: shifts and masks,
// because integer division is scalarised on software rasterisers and costs more than the fetch itself.
vec4 fetch(sampler2D tex, int index, int shift)
{
  return texelFetch(tex, ivec2(index & ((1 << shift) - 1), index >> shift), 0);
}

// Camera `index` of the camera table: 8 consecutive texels of one row, 2^shift cameras a row:
// v1 (w: 1 for a planar triangle's mirror pinhole), v2, v3, d1, d2, d3, two unused.
C3RC c3rc_load(sampler2D cams, int index, int shift, out bool planar)
{
  ivec2 at = ivec2((index & ((1 << shift) - 1)) << 3, index >> shift);
  C3RC cam;
  vec4 t0 = texelFetch(cams, at, 0);
  cam.v1 = t0.xyz;
  cam.v2 = texelFetch(cams, at + ivec2(1, 0), 0).xyz;
  cam.v3 = texelFetch(cams, at + ivec2(2, 0), 0).xyz;
  cam.d1 = texelFetch(cams, at + ivec2(3, 0), 0).xyz;
  cam.d2 = texelFetch(cams, at + ivec2(4, 0), 0).xyz;
  cam.d3 = texelFetch(cams, at + ivec2(5, 0), 0).xyz;
  planar = t0.w > 0.5;
  return cam;
}

// The index of the reflector camera ``index`` belongs to (the renderer's order of reflectors).
int c3rc_reflector_of(sampler2D cams, int index, int shift)
{
  ivec2 at = ivec2((index & ((1 << shift) - 1)) << 3, index >> shift);
  return int(texelFetch(cams, at + ivec2(1, 0), 0).w + 0.5);
}

// A reflector's own points nearer its camera's base than the self gap are its own image (see
// core/contract.py's SELF_GAP_EDGES and SELF_GAP_SPACINGS, defined for the shaders as C3RC_SELF_GAP_*).
float c3rc_self_gap(vec3 v1, vec3 v2, vec3 v3, float sp)
{
  float edge = max(distance(v1, v2), max(distance(v2, v3), distance(v3, v1)));
  return C3RC_SELF_GAP_EDGES * edge + C3RC_SELF_GAP_SPACINGS * sp;
}
