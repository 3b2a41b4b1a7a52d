// How high above its own plane each reflector triangle can see a mirror (addon/core/horizon.py, its
// float64 reference): one invocation per triangle, a depth-first walk of the mirrors' hierarchy
// (mirror_bvh.glsl) that opens only the boxes that could raise the bound found so far. The second
// hits' trace (forward_self.comp.glsl) skips a ray that leaves its triangle more steeply.
//
// In:  tris_tex, 3 texels a triangle (its corners, in the hierarchy's coordinates), 2^TRI_SHIFT
//      triangles a row; t_min: the trace's skip of the start's own neighbourhood.
// Out: bound_img, a texel a triangle: x the bound (1: traced whatever the ray), rounded up.
#define ACCEPT 0.05  // a box bounding the elevation this low is not opened
#define ROUND 1.0e-5  // float32's rounding of heights and distances, relative to the sizes in them

vec3 corner(int i, int k)
{
  return texelFetch(tris_tex, ivec2((i & ((1 << TRI_SHIFT) - 1)) * 3 + k, i >> TRI_SHIFT), 0).xyz;
}

// The bound from node's box for the triangle at c (unit normal n, radius r): its support above the
// plane over its least distance, -1 for an empty box or one wholly below the plane.
float box_bound(int node, vec3 c, vec3 n, float r, float scale)
{
  vec3 lo = bvh_texel(bvh_nodes, 2 * node).xyz, hi = bvh_texel(bvh_nodes, 2 * node + 1).xyz;
  if (lo.x > hi.x) {
    return -1.0;  // empty
  }
  vec3 mid = 0.5 * (lo + hi), half_size = 0.5 * (hi - lo);
  float slack = ROUND * (scale + length(mid) + length(half_size));
  float height = dot(mid - c, n) + dot(half_size, abs(n)) + slack;
  if (height <= 0.0) {
    return -1.0;
  }
  float gap = length(max(max(lo - c, c - hi), vec3(0.0))) - slack;
  return height / max(gap - r, t_min);
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= n_tris) {
    return;
  }
  ivec2 out_at = ivec2(i & ((1 << TRI_SHIFT) - 1), i >> TRI_SHIFT);
  vec3 p0 = corner(i, 0), p1 = corner(i, 1), p2 = corner(i, 2);
  vec3 nrm = cross(p1 - p0, p2 - p0);
  float len = length(nrm);
  if (!(len > 0.0)) {
    imageStore(bound_img, out_at, vec4(1.0));
    return;
  }
  vec3 n = nrm / len, c = (p0 + p1 + p2) / 3.0;
  float r = max(max(distance(p0, c), distance(p1, c)), distance(p2, c));
  float scale = length(c) + r;  // the coordinates' size: the rounding of a height or distance
  float best = -1.0;
  // Branch and bound: each box waits with its bound, the higher child on top, so the highest parts
  // (most often the triangle's own neighbourhood) come first and prune the rest.
  int stack[64];
  float bounds[64];
  int top = 0;
  stack[0] = 0;
  bounds[0] = box_bound(0, c, n, r, scale);
  top = 1;
  int first_leaf = n_leaves - 1;
  while (top > 0 && best < 1.0) {  // the bound is at most 1: once there, it is known
    top--;
    int node = stack[top];
    float bound = bounds[top];
    if (bound <= best) {
      continue;  // it cannot raise the bound
    }
    if (node >= first_leaf) {
      int slot0 = (node - first_leaf) * leaf_size;
      for (int k = 0; k < leaf_size; k++) {
        int s = slot0 + k;
        vec4 q0 = bvh_texel(bvh_slots, 6 * s);
        if (q0.w < 0.0) {
          continue;  // an empty slot
        }
        vec3 q1 = bvh_texel(bvh_slots, 6 * s + 1).xyz, q2 = bvh_texel(bvh_slots, 6 * s + 2).xyz;
        vec3 qc = (q0.xyz + q1 + q2) / 3.0;
        float qr = max(max(distance(q0.xyz, qc), distance(q1, qc)), distance(q2, qc));
        float slack = ROUND * (scale + length(qc) + qr);
        float h = max(max(dot(q0.xyz - c, n), dot(q1 - c, n)), dot(q2 - c, n)) + slack;
        if (h > 0.0) {
          best = max(best, h / max(distance(qc, c) - qr - slack - r, t_min));
        }
      }
    } else if (bound <= ACCEPT) {
      best = max(best, bound);
    } else if (top < 62) {
      int a = 2 * node + 1, b = 2 * node + 2;
      float ba = box_bound(a, c, n, r, scale), bb = box_bound(b, c, n, r, scale);
      if (ba > bb) {  // b below, a on top
        int t = a;
        a = b;
        b = t;
        float u = ba;
        ba = bb;
        bb = u;
      }
      if (ba > best) {
        stack[top] = a;
        bounds[top] = ba;
        top++;
      }
      if (bb > best) {
        stack[top] = b;
        bounds[top] = bb;
        top++;
      }
    } else {
      best = 1.0;  // deeper than the stack: traced
      break;
    }
  }
  imageStore(bound_img, out_at, vec4(min(best * (1.0 + ROUND) + ROUND, 1.0)));
}
