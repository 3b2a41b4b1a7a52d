// Backward phase on the GPU, its per-camera part (addon/core/culling.py's cull_setup in float32): one
// invocation per camera. It bounds the camera's rays by the root box (t_max_for_box, unless the CPU
// gave that bound), takes the six points {v_i, v_i + t d_i} whose convex hull holds the truncated view
// volume, and writes what every level of cull_level.comp.glsl tests a (camera, node) pair against:
// the axis-aligned bounds, the hull's supporting planes, the widened base triangle and rays of the facing tests.
// A camera whose bounds reach the root box is appended to the first level's (camera, root) pairs.
//
// The hull is built in coordinates relative to the camera's first vertex c, so float32 keeps its
// accuracy far from the origin; only the bounds and plane offsets go back to the tree's coordinates.
// Every plane's offset is the largest of n . p over the six points (so it bounds the hull whatever the
// normal's rounding), pushed out by the reference's margin plus the float32 rounding of the points, of
// those dot products and of the move back by c: the GPU's hull never excludes what the float64 one
// holds.
//
// In:  cams_in (CAM_IN texels a camera: c with w = the CPU's bound on t or -1; v_0 - c..v_2 - c
//      (differences taken in float64; the w of v_1 - c.. d_0 the slabs' turn-over times or -1, of d_1
//      the camera's place among those whose slabs are stored or -1);
//      d_0..d_2; the base vertices of the facing test). Out: cam_img (CAM_TEXELS a camera: lo + plane count,
//      hi, widened base, widened rays), planes_img (MAX_PLANES a camera), first_img (the live cameras' root pairs),
//      counters (0: live cameras, 1: unbounded cameras); with use_lod, lod_img (cull_lod_bounds.glsl;
//      the pixels per barycentric unit come in v_0 - c's w); slab_img (SLAB_TEXELS a slab, MAX_SLABS a
//      camera with a place: lo + plane count, hi, the planes), the hulls of the view volume's slabs where
//      the sweeping triangle turns over or narrows (addon/core/slabs.py), their count in hi's w of
//      cam_img and the place in the first widened base vertex's w.

#define REL_ROUND 1.0e-6   // float32 rounding of a point and of a dot product with it (16 ulps), relative
#define ULPS_8 4.8e-7    // 8 float32 ulps: a sum, a difference or a 3-term dot product, relative
#define REL_DEGENERATE 1.0e-5  // a bound computed from quantities this small (relative) is not trusted

vec3 fetch(int index)
{
  return texelFetch(cams_in, xy_of(index), 0).xyz;
}

// The distance from the origin to the triangle (a, b, c): core/culling.py's _min_norm_in_triangle.
float min_norm_in_triangle(vec3 a, vec3 b, vec3 c)
{
  vec3 p[3] = vec3[3](a, b, c);
  float best = 1.0 / 0.0;
  for (int k = 0; k < 3; k++) {
    vec3 s = p[k], e = p[(k + 1) % 3] - s;
    float ee = dot(e, e);
    float f = clamp(-dot(s, e) / (ee > 0.0 ? ee : 1.0), 0.0, 1.0);
    best = min(best, length(s + f * e));
  }
  vec3 nrm = cross(b - a, c - a);
  float nn = dot(nrm, nrm);
  if (nn > 0.0) {
    vec3 foot = nrm * (dot(nrm, a) / nn);
    bool inside = true;
    for (int k = 0; k < 3; k++) {
      vec3 s = p[k];
      inside = inside && dot(cross(p[(k + 1) % 3] - s, foot - s), nrm) >= 0.0;
    }
    if (inside) {
      best = min(best, length(foot));
    }
  }
  return best;
}

// Per camera, a ray length past which no point of the root box lies in the view volume (see
// t_max_for_box): inf where float32 cannot tell the rays from ones that never leave the box. v: the
// base relative to c.
float t_max_for_box(vec3 v[3], vec3 d[3], vec3 c)
{
  vec3 box_lo = root_lo - c, box_hi = root_hi - c;
  // The rounding of the box's move by c, a few ulps of the larger magnitude.
  float moved = ULPS_8 * (dot(max(abs(root_lo), abs(root_hi)), vec3(1.0)) + dot(abs(c), vec3(1.0)));
  vec3 s = d[0] + d[1] + d[2];
  float norm = length(s), dmax = max(max(length(d[0]), length(d[1])), length(d[2]));
  float t_dir = 1.0 / 0.0;
  if (norm > REL_DEGENERATE * dmax) {
    vec3 u = s / norm;
    float delta = min(min(dot(u, d[0]), dot(u, d[1])), dot(u, d[2]));
    vec3 reach = mix(box_lo, box_hi, greaterThan(u, vec3(0.0)));
    float top = dot(u, reach) - min(min(dot(u, v[0]), dot(u, v[1])), dot(u, v[2]));
    float slack = moved + REL_ROUND * (dot(abs(u), max(abs(box_lo), abs(box_hi))) + length(v[0]) + length(v[1]) + length(v[2]));
    if (delta > REL_DEGENERATE * dmax) {
      t_dir = max(top + slack, 0.0) / delta;
    }
  }
  float reach_r = 0.0;
  for (int i = 0; i < 8; i++) {
    vec3 corner = vec3((i & 4) != 0 ? box_hi.x : box_lo.x, (i & 2) != 0 ? box_hi.y : box_lo.y,
                       (i & 1) != 0 ? box_hi.z : box_lo.z);
    for (int k = 0; k < 3; k++) {
      reach_r = max(reach_r, distance(corner, v[k]));
    }
  }
  float m = min_norm_in_triangle(d[0], d[1], d[2]);
  float t_len = m > REL_DEGENERATE * dmax ? (reach_r * (1.0 + REL_ROUND) + moved) / m : 1.0 / 0.0;
  return min(t_dir, t_len) * (1.0 + 16.0 * REL_ROUND);
}

// The hull's faces among the 20 planes through three of the six points p (relative to c), either
// orientation, offsets from all six points pushed out by margin, then moved to the tree's coordinates;
// a plane already kept (the same normal, as a quad face's four triangles give) is not kept again.
// Returns how many are in kept (fewer planes only ever keep more nodes).
int hull_planes(vec3 p[6], vec3 c, float margin, float diag, out vec4 kept[MAX_PLANES])
{
  int count = 0;
  float tol = 1.0e-5 * diag;
  for (int i = 0; i < 6; i++) {
    for (int j = i + 1; j < 6; j++) {
      for (int k = j + 1; k < 6; k++) {
        vec3 n = cross(p[j] - p[i], p[k] - p[i]);
        float len = length(n);
        if (!(len > 1.0e-6 * diag * diag)) {
          continue;
        }
        n /= len;
        float pmax = -1.0 / 0.0, pmin = 1.0 / 0.0;
        for (int q = 0; q < 6; q++) {
          float x = dot(n, p[q]);
          pmax = max(pmax, x);
          pmin = min(pmin, x);
        }
        float pa = dot(n, p[i]);
        for (int side = 0; side < 2; side++) {
          bool face = side == 0 ? pmax - pa <= tol : pmin - pa >= -tol;
          vec4 plane = side == 0 ? vec4(n, -pmax - margin) : vec4(-n, pmin - margin);
          // n . (x - c) + w <= 0 is n . x + (w - n . c) <= 0, less the rounding of n . c and the sum.
          plane.w -= dot(plane.xyz, c) + ULPS_8 * (dot(abs(plane.xyz), abs(c)) + abs(plane.w));
          bool seen = false;
          for (int q = 0; q < count; q++) {
            seen = seen || dot(kept[q].xyz, plane.xyz) > 1.0 - 1.0e-6;
          }
          if (face && !seen && count < MAX_PLANES) {
            kept[count] = plane;
            count++;
          }
        }
      }
    }
  }
  return count;
}

// The points p (relative to c) bounded, widened by margin, in the tree's coordinates, widened by the
// rounding of that move.
void widened_bounds(vec3 p[6], vec3 c, float margin, out vec3 lo, out vec3 hi)
{
  lo = vec3(1.0 / 0.0);
  hi = vec3(-1.0 / 0.0);
  for (int k = 0; k < 6; k++) {
    lo = min(lo, p[k]);
    hi = max(hi, p[k]);
  }
  lo = (c + (lo - margin)) - ULPS_8 * (abs(c) + abs(lo) + margin);
  hi = (c + (hi + margin)) + ULPS_8 * (abs(c) + abs(hi) + margin);
}

void main()
{
  int cam = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (cam >= n_cams) {
    return;
  }
  int base = cam * CAM_IN;
  vec4 c0 = texelFetch(cams_in, xy_of(base), 0);
  vec3 c = c0.xyz;
  vec3 v[3] = vec3[3](fetch(base + 1), fetch(base + 2), fetch(base + 3));
  vec3 d[3] = vec3[3](fetch(base + 4), fetch(base + 5), fetch(base + 6));
  vec3 b[3] = vec3[3](fetch(base + 7), fetch(base + 8), fetch(base + 9));
  float t = c0.w >= 0.0 ? c0.w : t_max_for_box(v, d, c);
  if (use_lod == 1) {
    lod_bounds(cam, c, v, d, texelFetch(cams_in, xy_of(base + 1), 0).w);
  }
  bool unbounded = isinf(t);

  int out_base = cam * CAM_TEXELS;
  vec3 total = b[0] + b[1] + b[2];
  vec3 d_total = d[0] + d[1] + d[2];
  int slab_slot = int(texelFetch(cams_in, xy_of(base + 5), 0).w);  // its slabs' place, -1: none stored
  for (int k = 0; k < 3; k++) {  // the facing tests' base and rays, barycentrics in [-slack, 1 + 2 slack]
    vec3 corner = (1.0 + 3.0 * BASE_SLACK) * b[k] - BASE_SLACK * total;
    imageStore(cam_img, xy_of(out_base + 2 + k), vec4(corner, k == 0 ? float(slab_slot) : 0.0));
    imageStore(cam_img, xy_of(out_base + 5 + k), vec4((1.0 + 3.0 * BASE_SLACK) * d[k] - BASE_SLACK * d_total, 0.0));
  }
  if (unbounded) {  // every node is kept for it (no bounds, no planes), as in the reference
    imageAtomicAdd(counters, ivec2(1, 0), 1u);
    imageStore(cam_img, xy_of(out_base), vec4(vec3(-1.0 / 0.0), 0.0));
    imageStore(cam_img, xy_of(out_base + 1), vec4(vec3(1.0 / 0.0), 0.0));
    int slot = int(imageAtomicAdd(counters, ivec2(0, 0), 1u));
    imageStore(first_img, xy_of(slot), vec4(float(cam), 0.0, 0.0, 0.0));
    return;
  }

  vec3 p[6];
  vec3 lo = vec3(1.0 / 0.0), hi = vec3(-1.0 / 0.0);
  float size = 0.0, edge = 0.0;
  for (int k = 0; k < 3; k++) {
    p[k] = v[k];
    p[k + 3] = v[k] + t * d[k];
    edge = max(edge, distance(v[k], v[(k + 2) % 3]));
  }
  for (int k = 0; k < 6; k++) {
    lo = min(lo, p[k]);
    hi = max(hi, p[k]);
    size = max(size, dot(abs(p[k]), vec3(1.0)));
  }
  float diag = length(hi - lo);
  // The reference's margin, plus the rounding of v + t d and of a plane's n . p (each a few ulps of
  // the coordinates' magnitudes, far from the origin too). A slab's points are no larger (each is
  // between v and v + t d), so it bounds the slabs' too.
  float margin = REL_EDGE * edge + REL_EXTENT * diag + 2.0 * REL_ROUND * size + 1.0e-30;
  widened_bounds(p, c, margin, lo, hi);
  if (!(all(lessThanEqual(root_lo, hi)) && all(greaterThanEqual(root_hi, lo)))) {
    imageStore(cam_img, xy_of(out_base), vec4(lo, 0.0));
    imageStore(cam_img, xy_of(out_base + 1), vec4(hi, 0.0));
    return;  // sees nothing: no planes, not in the first level
  }
  // The slabs, where the sweeping triangle turns over or narrows (the CPU's times, ascending, -1 for
  // none: addon/core/slabs.py), those before this bound on t, each with the whole's margin.
  float times[3];
  int n_times = 0;
  for (int k = 0; k < 3 && use_slabs == 1 && slab_slot >= 0; k++) {
    float x = texelFetch(cams_in, xy_of(base + 2 + k), 0).w;
    if (x > 0.0 && x < t) {
      times[n_times] = x;
      n_times++;
    }
  }
  int n_slabs = n_times > 0 ? n_times + 1 : 0;
  for (int s = 0; s < n_slabs; s++) {
    float t0 = s == 0 ? 0.0 : times[s - 1], t1 = s == n_times ? t : times[s];
    vec3 q[6];
    for (int k = 0; k < 3; k++) {
      q[k] = v[k] + t0 * d[k];
      q[k + 3] = v[k] + t1 * d[k];
    }
    vec3 qlo = q[0], qhi = q[0];
    for (int k = 1; k < 6; k++) {
      qlo = min(qlo, q[k]);
      qhi = max(qhi, q[k]);
    }
    vec3 slo, shi;
    widened_bounds(q, c, margin, slo, shi);
    vec4 planes[MAX_PLANES];
    int n_planes = 0;
    int at = (slab_slot * MAX_SLABS + s) * SLAB_TEXELS;
    if (!(all(lessThanEqual(root_lo, shi)) && all(greaterThanEqual(root_hi, slo)))) {
      // The slab misses the tree: its bounds say so to every leaf, and it needs no planes (most of
      // a camera's slabs for a small object).
      imageStore(slab_img, xy_of(at), vec4(vec3(1.0 / 0.0), 0.0));
      imageStore(slab_img, xy_of(at + 1), vec4(vec3(-1.0 / 0.0), 0.0));
      continue;
    }
    n_planes = hull_planes(q, c, margin, length(qhi - qlo), planes);
    imageStore(slab_img, xy_of(at), vec4(slo, float(n_planes)));
    imageStore(slab_img, xy_of(at + 1), vec4(shi, 0.0));
    for (int k = 0; k < n_planes; k++) {
      imageStore(slab_img, xy_of(at + 2 + k), planes[k]);
    }
  }
  imageStore(cam_img, xy_of(out_base + 1), vec4(hi, float(n_slabs)));

  vec4 kept[MAX_PLANES];
  int count = hull_planes(p, c, margin, diag, kept);
  for (int q = 0; q < count; q++) {
    imageStore(planes_img, xy_of(cam * MAX_PLANES + q), kept[q]);
  }
  imageStore(cam_img, xy_of(out_base), vec4(lo, float(count)));
  int slot = int(imageAtomicAdd(counters, ivec2(0, 0), 1u));
  imageStore(first_img, xy_of(slot), vec4(float(cam), 0.0, 0.0, 0.0));
}
