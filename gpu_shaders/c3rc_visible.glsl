// Both forward paths: a reflected point's base must be the reflector surface its pixel shows. Reads
// the frame block and the reflectors' G-buffer (gbuf_position, gbuf_face: mirror_gbuffer.frag.glsl).

// Whether B, where a reflected point shows on its camera's base, at pixel position xy, is the reflectors' nearest surface there
// (rasterised: mirror_gbuffer, relative positions and the triangle's own normal). Where a nearer
// reflector, or a nearer part of the same one, hides B (the far wall of an open teapot seen through
// its near wall, a mirror behind another), the camera's projection is not what that pixel shows.
// B lies within a pixel of the pixel's centre. On the triangle seen there, B's eye ray meets that
// triangle's plane at B itself; on a neighbouring triangle its distance from the eye differs from
// the centre's by at most about the surface's change to the neighbouring pixels (per axis the
// smoother side, so that an edge of the surface does not widen it), twice that as a margin for
// curvature (a sphere's rim changes fastest outwards), plus float32's share.
bool base_visible(vec3 B, vec2 xy)
{
  ivec2 last = ivec2(frame.width, frame.height) - 1;
  ivec2 px = clamp(ivec2(floor(xy)), ivec2(0), last);
  vec4 g = texelFetch(gbuf_position, px, 0);
  if (g.w < 0.5) {
    return true;  // no reflector at this pixel's centre: B lies on a silhouette's pixel
  }
  vec3 eye = frame.eye.xyz;
  float dv = distance(g.xyz, eye), db = distance(B, eye);
  vec3 nf = texelFetch(gbuf_face, px, 0).xyz;
  vec3 ray = (B - eye) / max(db, 1.0e-30);
  float along = dot(ray, nf);
  if (abs(along) > 1.0e-6 * length(nf)) {
    float t_plane = dot(g.xyz - eye, nf) / along;  // where B's eye ray meets the seen triangle's plane
    if (abs(db - t_plane) <= 1.0e-3 * dv) {
      return true;
    }
  }
  float slope = 0.0;
  for (int axis = 0; axis < 2; axis++) {
    ivec2 step = axis == 0 ? ivec2(1, 0) : ivec2(0, 1);
    float side = 3.0e38;
    for (int k = -1; k <= 1; k += 2) {
      vec4 q = texelFetch(gbuf_position, clamp(px + k * step, ivec2(0), last), 0);
      if (q.w > 0.5) {
        side = min(side, abs(distance(q.xyz, eye) - dv));
      }
    }
    slope += side < 3.0e38 ? side : 0.0;
  }
  return db <= dv + 2.0 * slope + 1.0e-4 * dv;
}
