// The reflectors' triangles and their hierarchy (addon/core/mirror_bvh.py: MirrorMesh.tables): nodes
// in heap order, two texels each (lo, hi); leaf slots six texels each (p0 with the triangle's index,
// -1 for an empty slot; p1 with 1 for two-sided; p2; the vertex normals n0, n1, n2 with the tint).
// Tables are MIRROR_BVH_SHIFT texels a row wide.

vec4 bvh_texel(sampler2D tex, int i)
{
  return texelFetch(tex, ivec2(i & ((1 << MIRROR_BVH_SHIFT) - 1), i >> MIRROR_BVH_SHIFT), 0);
}

// Where the ray (o, 1 / d = inv) enters node ``node``'s box within [t_min, t_max]; +inf if not.
float bvh_entry(int node, vec3 o, vec3 inv, float t_min, float t_max)
{
  vec3 lo = bvh_texel(bvh_nodes, 2 * node).xyz, hi = bvh_texel(bvh_nodes, 2 * node + 1).xyz;
  if (lo.x > hi.x) {
    return 3.0e38;  // empty (the padding after the last triangle)
  }
  vec3 t0 = (lo - o) * inv, t1 = (hi - o) * inv;
  vec3 tn = min(t0, t1), tf = max(t0, t1);
  float enter = max(max(tn.x, tn.y), max(tn.z, t_min));
  float leave = min(min(tf.x, tf.y), min(tf.z, t_max));
  return enter <= leave ? enter : 3.0e38;
}

// Möller-Trumbore against the triangles of leaf ``leaf``: a hit nearer than t_hit (t > t_min, not on
// slot ``skip``) takes its place in (t_hit, best, uv).
void bvh_leaf(int leaf, vec3 o, vec3 d, float t_min, int skip, inout float t_hit, inout int best, inout vec2 uv)
{
  for (int k = 0; k < leaf_size; k++) {
    int slot = leaf * leaf_size + k;
    vec4 p0 = bvh_texel(bvh_slots, 6 * slot);
    if (p0.w < 0.0 || slot == skip) {
      continue;
    }
    vec3 e1 = bvh_texel(bvh_slots, 6 * slot + 1).xyz - p0.xyz;
    vec3 e2 = bvh_texel(bvh_slots, 6 * slot + 2).xyz - p0.xyz;
    vec3 p = cross(d, e2);
    float det = dot(e1, p);
    if (abs(det) <= 1.0e-12 * length(e1) * length(e2) * length(d)) {
      continue;
    }
    float f = 1.0 / det;
    vec3 s = o - p0.xyz;
    float u = dot(s, p) * f;
    vec3 q = cross(s, e1);
    float v = dot(d, q) * f;
    float t = dot(e2, q) * f;
    if (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > t_min && t < t_hit) {
      t_hit = t;
      best = slot;
      uv = vec2(u, v);
    }
  }
}

// The nearest hit of the ray o + t d with t_min < t, on any triangle but leaf slot ``skip``: its
// slot (-1 for none), t and the barycentrics (u, v) of p1 and p2. Depth first, the nearer child
// next and the farther one kept on a stack, dropped once a nearer hit lies before its entry.
// Why a loop down to a leaf inside the loop over leaves: llvmpipe runs a vector's lanes in
// lockstep, so one loop taking a box or a leaf a step made every lane pay a leaf's triangle tests at
// every step (one process, 7 rounds: the concave dish example's pass 36 -> 28 ms, the bench's teapot
// 20.5 -> 17.4 ms).
int bvh_hit(vec3 o, vec3 d, float t_min, int skip, out float t_hit, out vec2 uv)
{
  vec3 dd = mix(d, vec3(1.0e-30), equal(d, vec3(0.0)));
  vec3 inv = 1.0 / dd;
  int stack[64];
  float entry[64];
  int top = 0;
  int first_leaf = n_leaves - 1;
  int best = -1;
  t_hit = 3.0e38;
  uv = vec2(0.0);
  int node = bvh_entry(0, o, inv, t_min, t_hit) < 3.0e38 ? 0 : -1;
  while (node >= 0) {
    while (node >= 0 && node < first_leaf) {
      int a = 2 * node + 1, b = 2 * node + 2;
      float ea = bvh_entry(a, o, inv, t_min, t_hit), eb = bvh_entry(b, o, inv, t_min, t_hit);
      if (eb < ea) {
        int s = a;
        a = b;
        b = s;
        float e = ea;
        ea = eb;
        eb = e;
      }
      if (ea < 3.0e38) {
        if (eb < 3.0e38 && top < 64) {
          stack[top] = b;
          entry[top] = eb;
          top++;
        }
        node = a;
        continue;
      }
      node = -1;  // neither child: the next kept box
      while (top > 0 && node < 0) {
        top--;
        node = entry[top] <= t_hit ? stack[top] : -1;
      }
    }
    if (node < 0) {
      break;
    }
    bvh_leaf(node - first_leaf, o, d, t_min, skip, t_hit, best, uv);
    node = -1;
    while (top > 0 && node < 0) {
      top--;
      node = entry[top] <= t_hit ? stack[top] : -1;
    }
  }
  return best;
}

// The smooth normal at barycentrics uv of leaf slot ``slot``.
vec3 bvh_normal(int slot, vec2 uv)
{
  vec3 n0 = bvh_texel(bvh_slots, 6 * slot + 3).xyz, n1 = bvh_texel(bvh_slots, 6 * slot + 4).xyz;
  vec3 n2 = bvh_texel(bvh_slots, 6 * slot + 5).xyz;
  return normalize((1.0 - uv.x - uv.y) * n0 + uv.x * n1 + uv.y * n2);
}
