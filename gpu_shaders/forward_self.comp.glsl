// Compute forward phase, the mirror's second hits (addon/core/mirror_bvh.py): one invocation per
// pixel of the reflectors' screen rectangle. Its eye ray meets the nearest reflector triangle, the
// ray reflected there (the smooth normal) meets a reflector again: that hit is the mirror seen in
// itself, exact where its own points would be spread thin (a focus of reflected rays). It enters the
// push-back visibility like a one-pixel splat of the reflector's own points (kind 1), so a diffuse
// point nearer along the reflected ray still hides it. Coordinates: the tables are in world space,
// the frame's are relative (world = relative + origin.xyz).

#define SELF_RADIUS 0.7  // reaches its own pixel centre only
#define SELF_TOLERANCE 0.01  // push-back depth (scene diagonals) within which the own points blend
#define SELF_TOLERANCE_OTHER 0.002  // against a diffuse object's front surface

void main()
{
  ivec2 local = ivec2(gl_GlobalInvocationID.xy);
  if (local.x >= rect_w || local.y >= rect_h) {
    return;
  }
  ivec2 px = ivec2(rect_x, rect_y) + local;
  vec2 ndc = (vec2(px) + 0.5) / vec2(frame.width, frame.height) * 2.0 - 1.0;
  vec4 a = inv_viewproj * vec4(ndc, -1.0, 1.0), b = inv_viewproj * vec4(ndc, 1.0, 1.0);
  vec3 o = a.xyz / a.w;
  vec3 d = b.xyz / b.w - o;
  float t1;
  vec2 uv1;
  int s1 = bvh_hit(o, d, 0.0, -1, t1, uv1);
  if (s1 < 0) {
    return;
  }
  vec3 p0 = bvh_texel(bvh_slots, 6 * s1).xyz;
  vec4 p1 = bvh_texel(bvh_slots, 6 * s1 + 1);
  vec3 p2 = bvh_texel(bvh_slots, 6 * s1 + 2).xyz;
  vec3 B = o + t1 * d;
  vec3 n = bvh_normal(s1, uv1);
  vec3 view = normalize(d);
  // The front is the winding's side, as for the cameras (core/c3rc.py: the eye behind the plane).
  vec3 face = cross(p1.xyz - p0, p2 - p0);
  if (dot(face, view) > 0.0) {
    if (p1.w < 0.5) {
      return;  // a one-sided mirror seen from behind has no camera there: it reflects nothing
    }
    n = -n;
  }
  vec3 R = reflect(view, n);
  float t2;
  vec2 uv2;
  int s2 = bvh_hit(B, R, t_min, s1, t2, uv2);
  if (s2 < 0) {
    return;
  }
  vec3 P = B + t2 * R;
  vec3 tint = vec3(bvh_texel(bvh_slots, 6 * s2 + 3).w, bvh_texel(bvh_slots, 6 * s2 + 4).w,
                   bvh_texel(bvh_slots, 6 * s2 + 5).w);
  vec3 shown = c3rc_mirror_point(tint, bvh_normal(s2, uv2), R, P, frame.env_color, frame.n_lights);
  float depth = t2 * frame.depth_scale;  // R is a unit vector: t2 is the push-back distance |P - B|
  int slot = int(imageAtomicAdd(counter_img, ivec2(0), 1u));
  imageAtomicAdd(counter_img, ivec2(1, 0), 1u);  // the second hits' own count
  if (slot < record_capacity) {
    ivec2 at = ivec2(slot & ((1 << record_shift) - 1), slot >> record_shift);
    float si = 1.0 / (SELF_RADIUS * SELF_RADIUS);
    imageStore(rec_geo, at, vec4(vec2(px) + 0.5, depth, 1.0));
    imageStore(rec_ell, at, vec4(si, 0.0, si, SELF_TOLERANCE));
    imageStore(rec_col, at, vec4(shown, 1.0));
    imageStore(rec_pos, at, vec4(P * frame.pos_scale + 0.5, SELF_TOLERANCE_OTHER));
  }
  imageAtomicMin(depth_img, px, (floatBitsToUint(depth) & ~1u) | 1u);
  // Kept apart too: where a diffuse splat's core spills past its object's edge over this pixel
  // (its visibility wins, its weight stays below half), pass 3 shows the traced hit, not nothing.
  imageStore(self_color, px, vec4(shown, 1.0));
  imageStore(self_pos, px, vec4(P * frame.pos_scale + 0.5, 1.0));
}
