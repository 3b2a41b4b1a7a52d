// Compute forward phase, pass 1a (paper sec. 5.1): one invocation per POINTS_PER_INVOCATION
// consecutive candidate points of one (camera, leaf) pair of one source. The pair is found by binary
// search over the prefix sums of the pairs' invocation counts, so the list has no empty slots; the
// pair's row and its camera are read once for its points (on llvmpipe those reads were most of the
// pass: 175 of its 275 ms on the torus example, one point an invocation). The cubic is solved once; every valid root that can
// show (not a back face of a one-sided surface, not the camera's own surface, in front of the eye)
// is appended through a counter as a projection record, (t, barycentrics) and (camera, point).
// Pass 1b (forward_splats) splats only those. Why two passes: llvmpipe runs both sides of every
// branch with masked lanes, so a splat's code cost every candidate, valid or not (measured: the
// splat code took 60 of the single pass's 87 ms on 379k candidates, none of them executing it).


int find_pair(int i)
{
  // Largest p with prefix(p) <= i: prefix_tex holds the exclusive prefix sum of the pairs' counts (x)
  // and, per work group, the pair of its first invocation (y), which bound the search.
  int group = i / int(gl_WorkGroupSize.x), groups = (total + int(gl_WorkGroupSize.x) - 1) / int(gl_WorkGroupSize.x);
  int lo = int(fetch(prefix_tex, group, frame.pairs_shift).y);
  int hi = group + 1 < groups ? int(fetch(prefix_tex, group + 1, frame.pairs_shift).y) : pair_count - 1;
  while (lo < hi) {
    int mid = (lo + hi + 1) >> 1;
    if (int(fetch(prefix_tex, mid, frame.pairs_shift).x) <= i) {
      lo = mid;
    }
    else {
      hi = mid - 1;
    }
  }
  return lo;
}

// Barycentric offset per pixel on the camera's base triangle: 1 / the smallest singular value of its
// edges in pixels. A level-of-detail representative lands within frame.lod_px pixels of each of its
// points, so it may fall that far outside the camera whose triangle holds their images.
float bary_per_px(C3RC cam)
{
  vec2 half_size = 0.5 * vec2(frame.width, frame.height);
  vec4 c1 = frame.viewproj * vec4(cam.v1, 1.0), c2 = frame.viewproj * vec4(cam.v2, 1.0);
  vec4 c3 = frame.viewproj * vec4(cam.v3, 1.0);
  if (!(c1.w > 0.0 && c2.w > 0.0 && c3.w > 0.0)) {
    return 0.0;
  }
  vec2 p1 = c1.xy / c1.w * half_size, e1 = c2.xy / c2.w * half_size - p1, e2 = c3.xy / c3.w * half_size - p1;
  float a = dot(e1, e1), b = dot(e1, e2), d = dot(e2, e2);
  float lmin = 0.5 * (a + d) - sqrt(max(0.25 * (a - d) * (a - d) + b * b, 0.0));
  return 1.0 / sqrt(max(lmin, 1.0e-12));
}

void append(int cam, int point, float t, vec3 abc, float share, float thin)
{
  int slot = int(imageAtomicAdd(proj_counter, ivec2(0), 1u));
  if (slot >= record_capacity) {
    return;  // the CPU sees the count, grows the images and draws the frame again
  }
  ivec2 at = ivec2(slot & ((1 << record_shift) - 1), slot >> record_shift);
  imageStore(proj_tab, at, vec4(t, abc));
  imageStore(proj_ids, at, vec4(float(cam), float(point), share, thin));  // ids exact: below 2^24
}

// One candidate point: the leaf's point of rank `rank` (its progressive order) through camera cam_id.
void project_point(int cam_id, C3RC cam, bool planar, int max_roots, int point, int rank, int leaf_count,
                   int drawn)
{
  vec4 p_obj = fetch(points_tex, point, frame.points_shift);
  vec3 P = (model * vec4(p_obj.xyz, 1.0)).xyz;
  vec3 n = mat3(model) * fetch(normals_tex, point, frame.points_shift).xyz;
  // A representative (w > 1: it stands for several points) may land just outside this camera.
  float slack = p_obj.w > 1.0 ? min(frame.lod_px * bary_per_px(cam), 0.5) : 0.0;
  // A point facing away from the mirror is hidden by the surface in front of it (a two-sided
  // mirror's points show either side): where it faces away from the whole base, skip the solve.
  bool one_sided = mirror == 0 ? frame.cull_backfacing == 1 : mirror == 1;
  if (one_sided && c3rc_faces_away(cam, P, n, slack + C3RC_BARY_TOL)) {
    return;
  }
  // Only a diffuse source's samples (not representatives, which are already one per node, nor a
  // mirror's own points, which stay as dense as its self-gap test assumes).
  bool thinning = frame.thin_px2 > 0.0 && mirror == 0 && p_obj.w <= 1.0;
  // One solve gives every valid root (the sweeping analysis' flag caps them at one where it proved
  // no camera ray meets P twice).
  vec3 t3, b0, b1, b2;
  int n_valid = c3rc_roots(cam, planar, P, max_roots, slack, t3, b0, b1, b2);
  bool own = mirror != 0 && c3rc_reflector_of(cams_tex, cam_id, frame.cams_shift) == mirror_of;
  float gap = own ? c3rc_self_gap(cam.v1, cam.v2, cam.v3, spacing) : 0.0;
  for (int k = 0; k < n_valid; k++) {
    vec3 abc = k == 0 ? b0 : (k == 1 ? b1 : b2);
    float t = k == 0 ? t3.x : (k == 1 ? t3.y : t3.z);
    vec3 B = abc.x * cam.v1 + abc.y * cam.v2 + abc.z * cam.v3;
    bool ok = !(one_sided && dot(n, P - B) > 0.0);
    ok = ok && !(own && distance(P, B) < gap);  // the camera's own surface or its neighbours'
    ok = ok && (frame.viewproj * vec4(B, 1.0)).w > 0.0;
    // Within the slack of an edge the neighbouring camera takes the representative too: each takes
    // a share that ramps across the edge (half on it), so the two sum to one instead of two (box in
    // a sphere mirror at lod_px 1: 0.9 % spurious pixels without it, 0.5 % with it). Where the
    // neighbour does not take it (its own level of detail chose the points) the weight falls short:
    // the teapot's holes 2.3 -> 3.1 %.
    float share = slack > 0.0 ? clamp(0.5 + 0.5 * min(min(abc.x, abc.y), abc.z) / slack, 0.0, 1.0) : 1.0;
    // Thinning where the mirror minifies: a sample covering less than thin_px2 of the screen is
    // one of the first m = thinned_count of its leaf's progressive order (core/kdtree.py: every
    // prefix spreads over the leaf), each standing for count / m samples (its splat that much wider
    // in area; 1 / p would weigh a leaf drawn by few points up to twice and grow its silhouette).
    // Its neighbours in the leaf have about the same m, so the drawn ones are about a prefix and
    // their weights sum to one. The pair dispatched only `drawn` of them (the leaf probe's
    // estimate, forward_probe): where it is fewer, those are drawn, weighted as what they are.
    float thin = 1.0;
    if (ok && thinning && leaf_count > 1) {
      vec2 s1, s2, dd;
      float m = float(drawn);  // a fold: the footprint is unbounded, draw what was dispatched
      if (footprint(cam, abc, P, t, normalize(n), B, spacing, s1, s2, dd)) {
        m = min(thinned_count(abs(s1.x * s2.y - s1.y * s2.x), float(leaf_count)), float(drawn));
      }
      ok = float(rank) < m;
      thin = sqrt(float(leaf_count) / m);
    }
    if (ok) {
      append(cam_id, point, t, abc, share, thin);
    }
  }
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= total) {
    return;
  }
  int pair = find_pair(i);
  vec4 pr = fetch(pairs_tex, pair, frame.pairs_shift);
  // The leaf's count points in their progressive order; the pair dispatches the first `drawn`, this
  // invocation POINTS_PER_INVOCATION of them.
  int first = (i - int(fetch(prefix_tex, pair, frame.pairs_shift).x)) * POINTS_PER_INVOCATION;
  int cam_id = int(pr.x);
  int leaf_count = int(abs(pr.z) + 0.5), drawn = int(pr.w + 0.5);
  bool planar;
  C3RC cam = c3rc_load(cams_tex, cam_id, frame.cams_shift, planar);
  int max_roots = pr.z < 0.0 ? 3 : 1;  // the sweeping analysis' flag (z's sign): more than one root
  for (int k = 0; k < POINTS_PER_INVOCATION && first + k < drawn; k++) {
    project_point(cam_id, cam, planar, max_roots, int(pr.y) + first + k, first + k, leaf_count, drawn);
  }
}
