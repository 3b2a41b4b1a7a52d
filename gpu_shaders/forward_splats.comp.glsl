// Compute forward phase, pass 1b (paper sec. 6 with high-quality splats): one invocation per
// projection record of pass 1a (forward_project: a valid root that can show). Its splat (pixel
// centre, push-back depth, footprint radius from the projection's magnification) is written to the
// record images, and its depth goes into the visibility image with atomicMin over the footprint.
// All positions are relative to frame.eye's origin shift done on the CPU (float32 keeps its accuracy
// far from the world origin).

#define CORE 0.7  // the part of a splat's radius that writes visibility
#define SQRT2 1.41421356
// A representative's splat radius in its own spacings (sqrt(its points) sample spacings): far less
// than a sample's footprint_k, as representatives (the means of kd-tree cells) lie on a near-regular
// grid, unlike random samples. A wider one spills its weight over the points drawn beside it and grows
// silhouettes (with the shared edges of forward_project: 2.5 gives 1.1 % spurious pixels on the box
// in a sphere mirror at lod_px 1, 1.25 gives 0.5 %).
#define REP_FOOTPRINT_K 1.25

// Records are packed: a valid splat takes the next slot of the counter (pass 2 reads only those).
void write_record(vec4 geo, vec4 ell, vec4 col, vec4 pos)
{
  int slot = int(imageAtomicAdd(counter_img, ivec2(0), 1u));
  if (slot >= record_capacity) {
    return;  // the CPU sees the count, grows the images and draws the frame again
  }
  ivec2 at = ivec2(slot & ((1 << record_shift) - 1), slot >> record_shift);
  imageStore(rec_geo, at, geo);
  imageStore(rec_ell, at, ell);
  imageStore(rec_col, at, col);
  imageStore(rec_pos, at, pos);
}

void main()
{
  int i = int(gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x);
  if (i >= total) {
    return;
  }
  ivec2 at = ivec2(i & ((1 << record_shift) - 1), i >> record_shift);
  vec4 tab = imageLoad(proj_tab, at);
  vec4 ids = imageLoad(proj_ids, at);
  int point = int(ids.y + 0.5);
  bool planar;
  C3RC cam = c3rc_load(cams_tex, int(ids.x + 0.5), frame.cams_shift, planar);
  vec4 p_obj = fetch(points_tex, point, frame.points_shift);
  vec3 P = (model * vec4(p_obj.xyz, 1.0)).xyz;
  vec4 n_obj = fetch(normals_tex, point, frame.points_shift);
  // A kd-tree node's representative (level of detail) covers sqrt(its points) sample spacings, or
  // for a node longer than wide the square its radius (n_obj.w spacings) spans, whichever is more.
  // A thinned sample (forward_project) stands for ids.w^2 samples: that many times the area.
  float sp = spacing * max(p_obj.w, SQRT2 * n_obj.w) * max(ids.w, 1.0);
  vec3 n = normalize(mat3(model) * n_obj.xyz);
  vec3 base = fetch(colors_tex, point, frame.points_shift).rgb;  // a mirror point's: the tint
  float t = tab.x;
  vec3 abc = tab.yzw;
  vec3 B = abc.x * cam.v1 + abc.y * cam.v2 + abc.z * cam.v3;
  vec4 c = frame.viewproj * vec4(B, 1.0);
  vec2 xy = (c.xy / c.w * 0.5 + 0.5) * vec2(frame.width, frame.height);
  if (frame.hidden_test == 1 && !base_visible(B, xy)) {
    return;
  }
  // An elliptical splat (EWA): the sample's footprint scaled to footprint_k spacings (a
  // representative's to REP_FOOTPRINT_K of its own), widened by a
  // pixel-size low-pass (radius r_min_px) so tiny ones still reach a pixel centre, and capped at
  // r_max_px. Its covariance S = k^2 F F^T + r_min^2 I; a pixel at offset q has d^2 = q^T S^-1 q.
  // The weight makes a surface sampled at that spacing sum to about 1 anywhere, so half of that
  // marks its silhouette (pass 3).
  vec2 s1, s2, dd;
  bool bounded = footprint(cam, abc, P, t, n, B, sp, s1, s2, dd);
  float kk = p_obj.w > 1.0 ? REP_FOOTPRINT_K : frame.footprint_k;
  float k2 = kk * kk, r2 = frame.r_min_px * frame.r_min_px;
  vec3 S = bounded ? k2 * vec3(dot(vec2(s1.x, s2.x), vec2(s1.x, s2.x)), dot(vec2(s1.x, s2.x), vec2(s1.y, s2.y)),
                               dot(vec2(s1.y, s2.y), vec2(s1.y, s2.y)))
                   : vec3(0.0);  // (xx, xy, yy)
  float cell = bounded ? abs(s1.x * s2.y - s1.y * s2.x) : 0.0;  // pixels per sample
  if (!bounded) {  // a fold: as large as allowed, weight 1
    S = vec3(frame.r_max_px * frame.r_max_px, 0.0, frame.r_max_px * frame.r_max_px);
    cell = 3.14159265 * frame.r_max_px * frame.r_max_px / 3.0;
  }
  vec3 S0 = S;  // before the low-pass: the sample footprint itself
  S += vec3(r2, 0.0, r2);
  // Cap the extent (magnified regions): each principal axis at most r_max_px, so a footprint
  // stretched along a caustic keeps its width instead of shrinking to a sliver.
  float half_tr = 0.5 * (S.x + S.z);
  float disc = sqrt(max(0.25 * (S.x - S.z) * (S.x - S.z) + S.y * S.y, 0.0));
  float lmax = half_tr + disc, lmin2 = half_tr - disc;
  float rmax2 = frame.r_max_px * frame.r_max_px;
  if (lmax > rmax2) {
    // S = lmax e e^T + lmin2 (I - e e^T); with e e^T = (S - lmin2 I) / (lmax - lmin2).
    float l1 = rmax2, l2 = min(lmin2, rmax2);
    vec3 E = disc > 1.0e-12 ? (S - vec3(lmin2, 0.0, lmin2)) / (2.0 * disc) : vec3(0.5, 0.0, 0.5);
    S = l2 * vec3(1.0, 0.0, 1.0) + (l1 - l2) * E;
  }
  float detS = S.x * S.z - S.y * S.y;
  float norm = ids.z * cell * 3.0 / (3.14159265 * sqrt(max(detS, 1e-12)));
  vec3 Si = vec3(S.z, -S.y, S.x) / max(detS, 1e-12);  // S^-1 as (xx, xy, yy)
  float depth = distance(P, B) * frame.depth_scale;
  // Points within this push-back depth of the front surface blend with it: the world extent of the
  // splat, which grows where the mirror minifies (a pixel then spans many spacings), capped at
  // 10 % of the scene so that two surfaces stay apart.
  float lmin = 0.5 * (S0.x + S0.z) - sqrt(max(0.25 * (S0.x - S0.z) * (S0.x - S0.z) + S0.y * S0.y, 0.0));
  float world = frame.footprint_k * sp * max(1.0, 2.0 * frame.r_min_px / sqrt(max(lmin, 1.0e-12)));
  // Where the mirror magnifies, the front surface's depth changes across the shown splat by more
  // than the splat's world extent (B sweeps the base while P barely moves): its depth gradient per
  // pixel (dd through F^-1) times the ellipse's larger half-axis.
  if (bounded && abs(cell) > 1.0e-20) {
    vec2 grad = vec2(s2.y * dd.x - s1.y * dd.y, -s2.x * dd.x + s1.x * dd.y) / (s1.x * s2.y - s1.y * s2.x);
    world = max(world, length(grad) * sqrt(min(lmax, rmax2)));  // the capped larger half-axis
  }
  // At a fold the slope is unknown: the largest tolerance, as its extent is the largest allowed.
  float eps = bounded ? min(3.0 * world * frame.depth_scale, 0.1) + 1.0e-6 : 0.1;
  vec2 ext = sqrt(vec2(S.x, S.z));  // the ellipse's half extents in x and y
  // A mirror point shows what it reflects of the ray that reached it (colour alpha 1 marks it).
  vec3 shown = mirror == 0 ? c3rc_shade(base, n, P, normalize(B - P), gloss) + emission.rgb
                           : c3rc_mirror_point(base, n, normalize(P - B), P, frame.env_color, frame.n_lights);
  // Against a surface of the other kind (the mirror's own points against a diffuse object's) only
  // the splat's own extent counts: the nearer one hides the other instead of blending with it.
  float eps_other = min(world * frame.depth_scale, 0.005) + 1.0e-6;
  write_record(vec4(xy, depth, norm), vec4(Si, eps), vec4(shown, float(mirror != 0)),
               vec4(P * frame.pos_scale + 0.5, eps_other));
  // Visibility from the splat's core only: next to a silhouette the surface behind decides. A
  // representative stands for points up to its radius (n_obj.w spacings) farther: it hides only
  // what lies behind all of them, so its own points around it still reach the front surface.
  uint bits = floatBitsToUint(depth + spacing * n_obj.w * frame.depth_scale);
  bits = (bits & ~1u) | uint(mirror != 0);  // the lowest bit (one ulp of depth) says which kind won
  ivec2 lo = max(ivec2(floor(xy - CORE * ext)), ivec2(0));
  ivec2 hi = min(ivec2(ceil(xy + CORE * ext)), ivec2(frame.width, frame.height) - 1);
  vec3 core = Si / (CORE * CORE);  // the core's ellipse
  float core_det = core.x * core.z - core.y * core.y;
  for (int y = lo.y; y <= hi.y; y++) {
    ivec2 span = row_span(y, xy, core, core_det, CORE * ext.x, lo.x, hi.x);
    for (int x = span.x; x <= span.y; x++) {
      vec2 q = vec2(x, y) + 0.5 - xy;
      if (Si.x * q.x * q.x + 2.0 * Si.y * q.x * q.y + Si.z * q.y * q.y < CORE * CORE) {
        imageAtomicMin(depth_img, ivec2(x, y), bits);
      }
    }
  }
}
