// Compute forward phase, the mirror's second hits (addon/core/mirror_bvh.py). Where the reflectors'
// nearest surface is (rasterised, mirror_gbuffer), the ray reflected there (the smooth normal) meets a
// reflector again (traced through the hierarchy; t_min skips the start's own neighbourhood): that hit
// is the mirror seen in itself, exact where its own points would be spread thin (a focus of reflected
// rays). It enters the push-back visibility like a one-pixel splat of the reflector's own points
// (kind 1), so a diffuse point nearer along the reflected ray still hides it. All in the frame's
// relative coordinates.
//
// Three dispatches of this file, each over a list the one before appends to, sized by its count read
// back (an invocation with nothing to do still costs: on the bench's teapot the trace's 100k pixels
// that returned at once took 8 ms):
// - SELF_SELECT, one invocation per pixel of the rectangle, lists the pixels whose ray needs a trace
//   (a reflector there, not skipped by the horizon bound) with the ray;
// - SELF_TRACE, one per listed pixel, traces them and lists the hits;
// - the shading, one per hit, follows its further bounces and splats it.
// A fourth, SELF_CLEAR, clears the pixels the last shading wrote, at the start of the next frame: the
// traced images stay clear between frames without clearing them whole (two 512 x 512 RGBA32F images
// took about 1.5 ms a frame to clear).
// Why lists: llvmpipe runs a work group's lanes in lockstep, so a pixel with nothing to trace waited
// for its neighbours' traversals (on the bench's teapot a quarter of the mirror's pixels are traced:
// 14.4 -> 1.1 + 9.5 ms), and a miss for a hit's further bounces (a seventh of the rays hit: the
// trace and its bounces in one dispatch took 28 ms).

#define SELF_RADIUS 0.7  // reaches its own pixel centre only
#define SELF_TOLERANCE 0.01  // push-back depth (scene diagonals) within which the own points blend
#define SELF_TOLERANCE_OTHER 0.002  // against a diffuse object's front surface

#ifdef SELF_SELECT
// The pixel's second-hit ray: the reflectors' nearest surface B there (rasterised, mirror_gbuffer) and
// the direction R reflected at it. False where there is none: no reflector, a one-sided one seen from
// behind, or a ray the horizon bound proves misses every mirror (``skipped`` then).
bool second_ray(ivec2 px, out vec3 B, out vec3 R, out bool skipped)
{
  skipped = false;
  B = vec3(0.0);
  R = vec3(0.0);
  vec4 g = texelFetch(gbuf_position, px, 0);
  if (g.w < 0.5) {
    return false;
  }
  vec4 gn = texelFetch(gbuf_normal, px, 0);
  B = g.xyz;
  vec3 n = normalize(gn.xyz);
  vec2 ndc = (vec2(px) + 0.5) / vec2(frame.width, frame.height) * 2.0 - 1.0;
  vec4 a = inv_viewproj * vec4(ndc, -1.0, 1.0), b = inv_viewproj * vec4(ndc, 1.0, 1.0);
  vec3 view = normalize(b.xyz / b.w - a.xyz / a.w);
  if (g.w > 1.5) {  // seen from behind (its winding)
    if (gn.w < 0.5) {
      return false;  // a one-sided mirror seen from behind has no camera there: it reflects nothing
    }
    n = -n;
  }
  // The triangle's own normal, facing the viewer; the smooth one tilted as Cycles does where its
  // mirror would point into the surface (core/valid_reflection.py).
  vec4 face = texelFetch(gbuf_face, px, 0);
  vec3 ng = normalize(face.xyz);
  ng = dot(ng, view) > 0.0 ? -ng : ng;
  R = reflect(view, valid_reflection_normal(ng, -view, n));
  // A ray leaving its triangle's front more steeply than any mirror rises above the triangle's
  // plane meets none (addon/core/horizon.py): not traced. ng is the winding's normal here.
  skipped = g.w < 1.5 && dot(R, ng) > face.w + 1.0e-5;
  return !skipped;
}

void main()
{
  ivec2 local = ivec2(gl_GlobalInvocationID.xy);
  if (local.x >= rect_w || local.y >= rect_h) {
    return;
  }
  ivec2 px = ivec2(rect_x, rect_y) + local;
  vec3 B, R;
  bool skipped;
  if (second_ray(px, B, R, skipped)) {
    int slot = int(imageAtomicAdd(counter_img, ivec2(3, 0), 1u));
    ivec2 at = ivec2(slot & ((1 << SELF_LIST_SHIFT) - 1), slot >> SELF_LIST_SHIFT);
    imageStore(self_list, at, vec4(B, float(px.x)));
    imageStore(self_ray, at, vec4(R, float(px.y)));
  }
  else if (skipped) {
    imageAtomicAdd(counter_img, ivec2(2, 0), 1u);
  }
}
#elif defined(SELF_CLEAR)
void main()
{
  int h = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (h >= total) {  // the hits the last shading wrote
    return;
  }
  ivec2 hit = ivec2(h & ((1 << SELF_LIST_SHIFT) - 1), h >> SELF_LIST_SHIFT);
  ivec2 item = ivec2(texelFetch(self_hit, hit, 0).xy);
  ivec2 px = ivec2(int(texelFetch(self_list, item, 0).w), int(texelFetch(self_ray, item, 0).w));
  imageStore(self_color, px, vec4(0.0));
  imageStore(self_pos, px, vec4(0.0));
}
#else

// The hierarchy keeps its own coordinates through rigid moves: to_bvh (a rotation and a translation)
// takes the frame's relative ones there. A rotation keeps distances along a ray, so t is the same.
int trace(vec3 P, vec3 D, int skip, out float t, out vec2 uv)
{
  return bvh_hit((to_bvh * vec4(P, 1.0)).xyz, mat3(to_bvh) * D, t_min, skip, t, uv);
}

int list_index()
{
  return int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
}

ivec2 list_texel(int i)
{
  return ivec2(i & ((1 << SELF_LIST_SHIFT) - 1), i >> SELF_LIST_SHIFT);
}

#ifdef SELF_TRACE
void main()
{
  int i = list_index();
  if (i >= total) {  // the select pass's list length, read back
    return;
  }
  ivec2 item = list_texel(i);
  float t2;
  vec2 uv2;
  int s2 = trace(texelFetch(self_list, item, 0).xyz, texelFetch(self_ray, item, 0).xyz, -1, t2, uv2);
  if (s2 < 0) {
    return;
  }
  // Its ray's list texel and its leaf slot, as floats: exact (a table holds fewer than 2^24 slots).
  int slot = int(imageAtomicAdd(counter_img, ivec2(1, 0), 1u));  // the second hits' count
  imageStore(self_hit, list_texel(slot), vec4(vec2(item), float(s2), t2));
  imageStore(self_hit_uv, list_texel(slot), vec4(uv2, 0.0, 0.0));
}
#else
// The smooth normal at a hit, in the frame's relative coordinates.
vec3 hit_normal(int slot, vec2 uv)
{
  return transpose(mat3(to_bvh)) * bvh_normal(slot, uv);  // a rotation's inverse
}

vec3 slot_tint(int slot)
{
  return vec3(bvh_texel(bvh_slots, 6 * slot + 3).w, bvh_texel(bvh_slots, 6 * slot + 4).w,
              bvh_texel(bvh_slots, 6 * slot + 5).w);
}

// What the second hit (P on leaf slot s at uv, reached along D) shows, as Cycles' path goes on: where
// the ray it reflects meets a reflector again (the inside of a tube, a cavity), the hit there
// reflects in turn, each weighted by its Fresnel. Cycles scatters at most glossy_bounces times; the
// hit after the last scatter still takes the lamps and the world as direct light, which a mirror
// receives along its reflected ray (c3rc_mirror_point) unless a reflector blocks it: then black.
vec3 further_bounces(vec3 P, vec3 D, int s, vec2 uv)
{
  vec3 weight = vec3(1.0);
  for (int hit = 2; hit <= glossy_bounces + 1; hit++) {  // hit: the mirror hits so far, this one included
    vec3 n = hit_normal(s, uv);
    vec3 tint = slot_tint(s);
    vec3 R = reflect(D, n);  // as c3rc_mirror_point reflects
    float t;
    vec2 uv_next;
    int next = trace(P, R, s, t, uv_next);
    if (next < 0) {
      return weight * c3rc_mirror_point(tint, n, D, P, frame.env_color, frame.n_lights);
    }
    weight *= c3rc_metal_fresnel(tint, D, n);
    P += t * R;
    D = R;
    s = next;
    uv = uv_next;
  }
  return vec3(0.0);  // the last hit's direct light is blocked by a reflector: Cycles shows black
}

void main()
{
  int h = list_index();
  if (h >= total) {  // the trace's hits, read back
    return;
  }
  vec4 hit = texelFetch(self_hit, list_texel(h), 0);
  vec2 uv2 = texelFetch(self_hit_uv, list_texel(h), 0).xy;
  ivec2 item = ivec2(hit.xy);
  vec4 start = texelFetch(self_list, item, 0), dir = texelFetch(self_ray, item, 0);
  ivec2 px = ivec2(int(start.w), int(dir.w));
  vec3 B = start.xyz, R = dir.xyz;
  int s2 = int(hit.z);
  float t2 = hit.w;
  vec3 P = B + t2 * R;
  vec3 shown = further_bounces(P, R, s2, uv2);
  float depth = t2 * frame.depth_scale;  // R is a unit vector: t2 is the push-back distance |P - B|
  int slot = int(imageAtomicAdd(counter_img, ivec2(0), 1u));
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
#endif
#endif
