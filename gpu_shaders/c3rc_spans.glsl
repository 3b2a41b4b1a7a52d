// A splat's pixels row by row (forward_splats' visibility, forward_accumulate's sums): the pixels
// of a row whose centres can lie inside an ellipse, so a pass visits its ellipse, not its bounding
// box (which held 7.6 times its pixels on the chrome torus example).

// Row y's pixels (x from .x to .y) whose centres may lie in the ellipse of inverse covariance Si
// (determinant det, half width ext_x) about xy, within the box's columns lo_x..hi_x: those whose
// centre is within the ellipse's chord on the row's centre line, the chord widened by more than
// float32 rounds it (about ext_x sqrt(eps) from det's rounding, and the centre's), so it holds every
// pixel the caller's own test (d2 < 1) takes; a wider span only costs visits.
ivec2 row_span(int y, vec2 xy, vec3 Si, float det, float ext_x, int lo_x, int hi_x)
{
  if (!(Si.x > 0.0)) {
    return ivec2(lo_x, hi_x);
  }
  float qy = float(y) + 0.5 - xy.y;
  float margin = 1.0e-3 * (ext_x + 1.0) + 1.0e-6 * abs(xy.x);
  float half_width = sqrt(max(Si.x - qy * qy * det, 0.0)) / Si.x + margin;
  float mid = xy.x - 0.5 - Si.y * qy / Si.x;  // pixel x's centre is x + 0.5
  float first = floor(mid - half_width) + 1.0, last = ceil(mid + half_width) - 1.0;
  // Clamped as floats, and NaN-safe (a comparison with NaN is false): then the box's whole row.
  first = first >= float(lo_x) ? first : float(lo_x);
  last = last <= float(hi_x) ? last : float(hi_x);
  return ivec2(int(first), int(last));
}
