// Backward phase on the GPU (paper sec. 5.2 and 8): one level of the kd-tree traversal, one invocation
// per (camera, node) pair of that level, the same tests as addon/core/culling.py's cull() in the same
// order: the camera's bounds, its hull planes, the normal cones (core/facing.py) and the level of
// detail (core/lod.py's node_magnification over the camera's binned bounds). A pair that passes is
// appended as a representative, a leaf, or its node's children for the next level, each list through
// its own counter. Tests only ever keep more than the float64 reference: each comparison allows the
// float32 rounding of its terms (culling never loses a valid projection).
//
// Per-camera tables (2^12 texels a row, `stride` texels a camera), written by cull_setup.comp.glsl
// (Blender's dispatch ends with a texture-fetch barrier):
// cam_tex (lo + plane count, hi; the widened base triangle's three vertices, the widened rays),
// planes_tex (MAX_PLANES a camera, the first `count` used); lod_tex (LOD_TEXELS: see gpu/cull.py);
// slab_tex (SLAB_TEXELS a slab, MAX_SLABS a camera with slabs, at the place in cam_tex's third texel's w,
// as many as hi's w: the hulls of the view volume's slabs, addon/core/slabs.py, which a leaf must meet
// one of).
// Per node: node_tex (lo + first child, hi + child count, the representative's radius), cone_tex
// (axis + sin half-angle, centre + bounding radius, min axis . P; read only with `facing`).

#define NODE_TEXELS 3
#define CONE_TEXELS 3
#define REL_PLANE 1.0e-6  // the same for a box against a plane (16 ulps)

vec4 at(sampler2D tex, int index)
{
  return texelFetch(tex, xy_of(index), 0);
}

// A leaf pair (list 1, with its magnification bound: thinning, core/frame.py) or a representative
// pair (list 2), both lists running over the levels; the CPU sees a count over out_capacity and
// traverses again with larger lists.
void emit(int list, vec2 pair, float mag)
{
  int slot = int(imageAtomicAdd(counters, ivec2(list, 0), 1u));
  ivec2 xy = xy_of(slot);
  if (slot >= out_capacity) {
    return;
  }
  if (list == 1) {
    imageStore(leaf_img, xy, vec4(pair, mag, 0.0));
  }
  else {
    imageStore(rep_img, xy, vec4(pair, mag, 0.0));
  }
}

// Upper bound of pixels per object unit over the node box seen by the camera (see lod.py).
float node_magnification(int cam, vec3 lo, vec3 hi)
{
  int base = cam * LOD_TEXELS;
  vec4 a = at(lod_tex, base), b = at(lod_tex, base + 1), c = at(lod_tex, base + 2);
  vec3 u = a.xyz;
  float u_min = a.w, u_max = b.x, b_min = b.y, b_max = b.z;
  if (!(u_min > 0.0)) {
    return 1.0 / 0.0;
  }
  float p_hi = dot(max(u * lo, u * hi), vec3(1.0)), p_lo = dot(min(u * lo, u * hi), vec3(1.0));
  float slack = REL32 * (dot(abs(u), max(abs(lo), abs(hi))) + abs(b_min) + abs(b_max));
  float t_lo = max((p_lo - slack - b_max) / u_max, 0.0);
  float t_hi = max((p_hi + slack - b_min) / u_min, t_lo);
  float t0 = c.x, scale = c.y, lr = c.z;
  // The bins the t-range overlaps, widened by a thousandth of a bin each way (float32 logarithms).
  float klo = log(1.0 + max(t_lo - t0, 0.0) / scale) / lr - 1.0e-3;
  float khi = log(1.0 + max(t_hi - t0, 0.0) / scale) / lr + 1.0e-3;
  int k_lo = klo >= 0.0 ? int(min(klo, float(BINS - 1))) : 0;  // NaN (lr 0) -> 0
  int k_hi = khi >= 0.0 ? int(min(khi, float(BINS - 1))) : BINS - 1;
  k_hi = max(k_hi, k_lo);
  int level = findMSB(k_hi - k_lo + 1);
  int i1 = level * BINS + k_lo, i2 = level * BINS + k_hi - (1 << level) + 1;
  float m1 = at(lod_tex, base + 3 + (i1 >> 2))[i1 & 3];
  float m2 = at(lod_tex, base + 3 + (i2 >> 2))[i2 & 3];
  return max(m1, m2);
}

// Whether the box (centre, half size) is outside one of the count planes at texel base of tex.
bool outside_planes(sampler2D tex, int base, int count, vec3 centre, vec3 half_size)
{
  for (int p = 0; p < count; p++) {
    vec4 pl = at(tex, base + p);
    float nc = dot(pl.xyz, centre), nh = dot(abs(pl.xyz), half_size);
    // The rounding of the centre and half size, of each product and of each sum is below REL_PLANE
    // of the sum of their magnitudes (at most about 9 float32 ulps; cull_setup's planes are exact).
    if (nc - nh + pl.w > REL_PLANE * (dot(abs(pl.xyz), abs(centre)) + nh + abs(pl.w))) {
      return true;
    }
  }
  return false;
}

// Whether the box [lo, hi] meets one of the n_slabs slab hulls stored at place slot (bounds, then
// planes).
bool meets_a_slab(int slot, int n_slabs, vec3 lo, vec3 hi)
{
  vec3 centre = 0.5 * (lo + hi), half_size = 0.5 * (hi - lo);
  for (int s = 0; s < n_slabs; s++) {
    int base = (slot * MAX_SLABS + s) * SLAB_TEXELS;
    vec4 a = at(slab_tex, base), b = at(slab_tex, base + 1);
    if (all(lessThanEqual(lo, b.xyz)) && all(greaterThanEqual(hi, a.xyz)) &&
        !outside_planes(slab_tex, base + 2, int(a.w + 0.5), centre, half_size)) {
      return true;
    }
  }
  return false;
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= n_pairs) {
    return;
  }
  vec4 pr = imageLoad(pairs_img, xy_of(i));
  int cam = int(pr.x + 0.5), node = int(pr.y + 0.5);
  vec4 n0 = at(node_tex, node * NODE_TEXELS), n1 = at(node_tex, node * NODE_TEXELS + 1);
  vec3 lo = n0.xyz, hi = n1.xyz;
  vec4 c0 = at(cam_tex, cam * CAM_TEXELS), c1 = at(cam_tex, cam * CAM_TEXELS + 1);
  vec3 clo = c0.xyz, chi = c1.xyz;
  bool keep = all(lessThanEqual(lo, chi)) && all(greaterThanEqual(hi, clo));
  vec3 centre = 0.5 * (lo + hi), half_size = 0.5 * (hi - lo);
  keep = keep && !outside_planes(planes_tex, cam * MAX_PLANES, int(c0.w + 0.5), centre, half_size);
  if (keep && use_facing >= 1) {
    vec4 cone_a = at(cone_tex, node * CONE_TEXELS), cone_b = at(cone_tex, node * CONE_TEXELS + 1);
    vec4 cone_c = at(cone_tex, node * CONE_TEXELS + 2);  // every point faces away from every point of the (widened) base: no candidate
    vec3 w1 = at(cam_tex, cam * CAM_TEXELS + 2).xyz, w2 = at(cam_tex, cam * CAM_TEXELS + 3).xyz;
    vec3 w3 = at(cam_tex, cam * CAM_TEXELS + 4).xyz;
    vec3 axis = cone_a.xyz;
    float max_b = max(max(dot(axis, w1), dot(axis, w2)), dot(axis, w3));
    float reach = max(max(distance(w1, cone_b.xyz), distance(w2, cone_b.xyz)), distance(w3, cone_b.xyz)) + cone_b.w;
    float margin = REL32 * (abs(cone_c.x) + abs(max_b) + reach);
    if (cone_c.x - max_b > cone_a.w * reach + margin) {
      keep = false;
    }
    if (use_facing == 2) {  // a reflector's own points (t > 0): every point faces every widened ray
      bool all_away = true;
      for (int k = 0; k < 3; k++) {
        vec3 w = at(cam_tex, cam * CAM_TEXELS + 5 + k).xyz;
        float len = length(w);
        all_away = all_away && dot(axis, w) - cone_a.w * len > 2.0 * REL32 * len;
      }
      keep = keep && !all_away;
    }
  }
  if (!keep) {
    return;
  }
  imageAtomicAdd(counters, ivec2(3, 0), 1u);  // passed: the level's statistic
  // Level of detail (0 x inf, a point-sized node at a fold, is NaN: not representable).
  float radius = at(node_tex, node * NODE_TEXELS + 2).x;
  float mag = use_lod == 1 ? node_magnification(cam, lo, hi) : 1.0 / 0.0;
  if (use_lod == 1 && radius * mag <= lod_px) {
    emit(2, pr.xy, mag);
    return;
  }
  int count = int(n1.w + 0.5);
  if (count == 0) {
    // A leaf no slab hull of a camera whose sweeping triangle turns over reaches holds no valid
    // projection (its inner nodes are not tested: the leaves are most of the pairs and the gain).
    int n_slabs = int(c1.w + 0.5);
    int slot = int(at(cam_tex, cam * CAM_TEXELS + 2).w + 0.5);
    if (n_slabs > 0 && !meets_a_slab(slot, n_slabs, lo, hi)) {
      imageAtomicAdd(counters, ivec2(4, 0), 1u);
      return;
    }
    emit(1, pr.xy, mag);
    return;
  }
  int first = int(imageAtomicAdd(counters, ivec2(0, 0), uint(count))) - next_base;
  for (int k = 0; k < count; k++) {  // 8 children at most: next_capacity = 8 x the level's pairs fits
    int slot = first + k;
    {
      imageStore(next_img, xy_of(slot), vec4(pr.x, n0.w + float(k), 0.0, 0.0));
    }
  }
}
