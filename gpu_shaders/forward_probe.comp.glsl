// Compute forward phase, pass 0 (thinning, before pass 1a): one invocation per (camera, leaf) pair of
// one source. It projects the first PROBES points of the leaf's progressive order (spread over the
// leaf, core/kdtree.py) and writes how many of the leaf's points pass 1a should dispatch: the
// thinned count of the largest footprint among them, times SAFETY for the rest of the leaf. The
// count only decides which points are solved: pass 1a weighs each drawn point by what was drawn, so
// an estimate too low blurs that leaf a little. Without a valid projection among the probes (most
// of the leaf lies outside the camera) the whole leaf is dispatched: a quarter of it opened holes
// where the part this camera shows was not small (19 of 3,951 pixels, tests/test_thinning.py).
#define PROBES 4
#define SAFETY 2.0

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= pair_count) {
    return;
  }
  vec4 pr = fetch(pairs_tex, i, frame.pairs_shift);
  int cam_id = int(pr.x + 0.5), start = int(pr.y + 0.5), count = int(abs(pr.z) + 0.5);
  int max_roots = pr.z < 0.0 ? 3 : 1;
  bool planar;
  C3RC cam = c3rc_load(cams_tex, cam_id, frame.cams_shift, planar);
  float cell = 0.0, stretch = 0.0;  // largest area and largest singular value of a footprint
  bool unbounded = false, seen = false;
  for (int j = 0; j < PROBES && j < count; j++) {
    vec4 p_obj = fetch(points_tex, start + j, frame.points_shift);
    vec3 P = (model * vec4(p_obj.xyz, 1.0)).xyz;
    vec3 n = normalize(mat3(model) * fetch(normals_tex, start + j, frame.points_shift).xyz);
    vec3 t3, b0, b1, b2;
    int n_valid = c3rc_roots(cam, planar, P, max_roots, 0.0, t3, b0, b1, b2);
    seen = seen || n_valid > 0;
    for (int k = 0; k < n_valid; k++) {
      vec3 abc = k == 0 ? b0 : (k == 1 ? b1 : b2);
      float t = k == 0 ? t3.x : (k == 1 ? t3.y : t3.z);
      vec3 B = abc.x * cam.v1 + abc.y * cam.v2 + abc.z * cam.v3;
      vec2 s1, s2, dd;
      if (footprint(cam, abc, P, t, n, B, spacing, s1, s2, dd)) {
        float det = abs(s1.x * s2.y - s1.y * s2.x), a = dot(s1, s1) + dot(s2, s2);
        cell = max(cell, det);
        stretch = max(stretch, sqrt(0.5 * (a + sqrt(max(a * a - 4.0 * det * det, 0.0)))));
      }
      else {
        unbounded = true;  // a fold: draw them all
      }
    }
  }
  float m = unbounded || !seen ? float(count) : min(thinned_count(SAFETY * cell, float(count)), float(count));
  // y: the leaf's pixels per world unit at its probes (the level of detail's magnification, exact
  // there instead of bounded; inf where unknown), for the CPU's choice of its representative.
  float mag = unbounded || !seen ? 1.0e30 : stretch / spacing;
  imageStore(counts_img, ivec2(i & ((1 << frame.pairs_shift) - 1), i >> frame.pairs_shift), vec4(m, mag, 0.0, 0.0));
}
