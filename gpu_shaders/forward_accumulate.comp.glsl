// Compute forward phase, pass 2: every splat within its depth tolerance of the front surface (the
// visibility image's minimum) adds its colour and position, weighted by a smooth kernel of the
// distance from its centre, into fixed-point sums (atomicAdd on R32UI: 8 channels a pixel, acc_at). Pixel centres no splat covers get nothing: silhouettes do not grow.
#define FIXED 65536.0  // weights and positions (in [0, 1])
#define COLOR_FIXED 4096.0  // colours up to 64: 16k splats a pixel before a channel overflows

// The sums of pixel (x, y): 8 channels in an acc_cols x (8 / acc_cols) block, the layout that fits
// the viewport in the GPU's largest image (compute_forward.accum_layout). The image holds the
// window (acc_x, acc_y, acc_w, acc_h) of pixels that pass 3 reads (compute_forward.sums_window):
// the reflectors' rectangle and its ring of neighbours. A splat's pixels outside it are never read, so
// they are not summed, and clearing the sums costs the window, not the viewport.
ivec2 acc_at(int x, int y, int c)
{
  x -= acc_x;
  y -= acc_y;
  return ivec2(x * acc_cols + c % acc_cols, y * (8 / acc_cols) + c / acc_cols);
}

void main()
{
  // 2^LANES_LOG2 invocations a record (gpu_shaders.ACCUMULATE_LANES): lane k takes pixels k, k + lanes,
  // ... of the ellipse's row spans in turn, so a large splat's pixels spread over the lanes of a
  // vector. Spans, not the bounding box: a splat's box holds several times its pixels (the chrome
  // torus example: 2.5 M box pixels against 0.32 M within the ellipses).
  int id = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  int i = id >> LANES_LOG2, lane = id & ((1 << LANES_LOG2) - 1);
  if (i >= min(int(imageLoad(counter_img, ivec2(0)).r), total)) {
    return;  // total: the capacity; the counter: how many records pass 1 wrote
  }
  ivec2 at = ivec2(i & ((1 << record_shift) - 1), i >> record_shift);
  vec4 geo = imageLoad(rec_geo, at);  // centre (px), push-back depth, weight normalisation
  vec4 ell = imageLoad(rec_ell, at);  // the ellipse's inverse covariance (xx, xy, yy), depth tolerance
  vec4 col = imageLoad(rec_col, at);  // alpha 1: a reflector's own point (self-reflection)
  vec4 pos_eps = imageLoad(rec_pos, at);  // relative position, tolerance against the other kind
  vec3 pos = pos_eps.xyz;
  uint kind = col.a > 0.5 ? 1u : 0u;
  vec2 xy = geo.xy;
  vec3 Si = ell.xyz;
  float det = Si.x * Si.z - Si.y * Si.y;
  vec2 ext = sqrt(max(vec2(Si.z, Si.x) / det, vec2(0.0)));  // half extents: sqrt of S's diagonal
  ivec2 lo = max(ivec2(floor(xy - ext)), ivec2(acc_x, acc_y));
  ivec2 hi = min(ivec2(ceil(xy + ext)), ivec2(acc_x + acc_w, acc_y + acc_h) - 1);
  int y = lo.y;
  ivec2 span = row_span(y, xy, Si, det, ext.x, lo.x, hi.x);
  int offset = lane;  // this lane's next pixel, counted from the start of row y's span
  for (; y <= hi.y; offset += 1 << LANES_LOG2) {
    while (y <= hi.y && offset > span.y - span.x) {  // on to the rows below
      offset -= max(span.y - span.x + 1, 0);
      y++;
      span = row_span(y, xy, Si, det, ext.x, lo.x, hi.x);
    }
    if (y > hi.y) {
      break;
    }
    int x = span.x + offset;
    {
      vec2 q = vec2(x, y) + 0.5 - xy;
      float d2 = Si.x * q.x * q.x + 2.0 * Si.y * q.x * q.y + Si.z * q.y * q.y;
      if (d2 >= 1.0) {
        continue;
      }
      uint front_bits = imageLoad(depth_img, ivec2(x, y)).r;
      float front = uintBitsToFloat(front_bits);
      if (abs(geo.z - front) > ((front_bits & 1u) == kind ? ell.w : pos_eps.w)) {
        continue;  // not the front surface at this pixel (behind it, or a nearer one's fringe)
      }
      float w = geo.w * (1.0 - d2) * (1.0 - d2);
      uint wq = uint(w * FIXED + 0.5);
      if (wq == 0u) {
        continue;
      }
      imageAtomicAdd(accum_img, acc_at(x, y, 0), wq);
      imageAtomicAdd(accum_img, acc_at(x, y, 1), uint(w * clamp(col.r, 0.0, 64.0) * COLOR_FIXED + 0.5));
      imageAtomicAdd(accum_img, acc_at(x, y, 2), uint(w * clamp(col.g, 0.0, 64.0) * COLOR_FIXED + 0.5));
      imageAtomicAdd(accum_img, acc_at(x, y, 3), uint(w * clamp(col.b, 0.0, 64.0) * COLOR_FIXED + 0.5));
      if (positions == 0) {
        continue;  // only the colour is read (the viewport): atomics are most of this pass's time
      }
      imageAtomicAdd(accum_img, acc_at(x, y, 4), uint(w * clamp(pos.x, 0.0, 1.0) * FIXED + 0.5));
      imageAtomicAdd(accum_img, acc_at(x, y, 5), uint(w * clamp(pos.y, 0.0, 1.0) * FIXED + 0.5));
      imageAtomicAdd(accum_img, acc_at(x, y, 6), uint(w * clamp(pos.z, 0.0, 1.0) * FIXED + 0.5));
      if (col.a > 0.5) {
        imageAtomicAdd(accum_img, acc_at(x, y, 7), wq);
      }
    }
  }
}
