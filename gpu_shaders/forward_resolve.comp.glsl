// Compute forward phase, pass 3: normalise the weighted sums of each pixel into its reflected colour
// (alpha 1 where the splats cover its centre, 0 elsewhere) and its world position (relative, as pass 1 wrote
// it; w says whether the mirror's own points won there). A pixel the splats leave empty shows the
// mirror's traced second hit where it has one. One invocation per pixel of the reflectors' screen
// rectangle (rect_x, rect_y, rect_w, rect_h): the composite reads no other, and nothing writes the
// rest. The sums cover the window (acc_x, acc_y) of the rectangle and its ring of neighbours
// (forward_accumulate.comp.glsl).
#define FIXED 65536.0
#define COLOR_FIXED 4096.0
#define FILL_NEIGHBOURS 7  // a one-pixel hole has 8, the end of a one-pixel crack 7, a pixel in it 6

ivec2 acc_at(int x, int y, int c)  // as forward_accumulate.comp.glsl lays the sums out
{
  x -= acc_x;
  y -= acc_y;
  return ivec2(x * acc_cols + c % acc_cols, y * (8 / acc_cols) + c / acc_cols);
}

float acc(ivec2 px, int c)
{
  return float(imageLoad(accum_img, acc_at(px.x, px.y, c)).r);
}

void main()
{
  ivec2 local = ivec2(gl_GlobalInvocationID.xy);
  if (local.x >= rect_w || local.y >= rect_h) {
    return;  // the rectangle lies within the viewport
  }
  ivec2 px = ivec2(rect_x, rect_y) + local;
  float w = acc(px, 0);
  // Splat weights sum to about 1 on a sampled surface: below half, the pixel centre is outside it
  // (its silhouette), so the pixel stays empty and silhouettes do not grow. Except in a crack: a
  // pixel some splat reaches, with at least FILL_NEIGHBOURS of its 8 neighbours covered, lies inside
  // the surface (where two cameras' shares of a level-of-detail representative fell short, or
  // neighbouring splats leave a gap where the mirror magnifies). Outside a straight silhouette 3
  // neighbours are covered, outside a concave corner 5: silhouettes still do not grow.
  if (w < 0.5 * FIXED) {
    int covered = 0;
    for (int k = 0; k < 9 && w > 0.0; k++) {
      ivec2 q = px + ivec2(k % 3 - 1, k / 3 - 1);
      bool inside = k != 4 && all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, ivec2(width, height)));
      covered += inside && acc(q, 0) >= 0.5 * FIXED ? 1 : 0;
    }
    if (covered < FILL_NEIGHBOURS) {
      vec4 traced = imageLoad(self_color, px);  // the mirror's traced second hit (forward_self)
      imageStore(color_out, px, traced.a > 0.5 ? traced : vec4(0.0));
      if (positions != 0) {
        imageStore(position_out, px, traced.a > 0.5 ? vec4(imageLoad(self_pos, px).xyz, 2.0) : vec4(0.0));
      }
      return;
    }
  }
  vec3 c = vec3(acc(px, 1), acc(px, 2), acc(px, 3)) * (FIXED / COLOR_FIXED) / w;
  imageStore(color_out, px, vec4(c, 1.0));
  if (positions == 0) {
    return;  // nothing reads the positions (not summed, forward_accumulate): none written
  }
  vec3 p = vec3(acc(px, 4), acc(px, 5), acc(px, 6)) / w;
  // position w: 1 plus the share of the reflectors' own points (above 1.5 the pixel shows the mirror).
  imageStore(position_out, px, vec4(p, 1.0 + acc(px, 7) / w));
}
