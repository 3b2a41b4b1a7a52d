// The headless backdrop (core/backdrop.py): a diffuse mesh's corners. viewproj is depth_only's product
// for the same batch (the depths meet; C3RC_DEPTH_BIAS lets the backdrop pass against them); the
// model rows place it in the frame's relative coordinates, in which the points are shaded (its
// object's matrix and the batch's rigid motion since it was built).
void main()
{
  vec4 p = vec4(pos, 1.0);
  v_pos = vec3(dot(model_x, p), dot(model_y, p), dot(model_z, p));
  // The inverse transpose of the linear part (rows a, b, c) times its determinant: rows b x c, c x a,
  // a x b (the fragment turns the normal to the viewer, so the determinant's sign does not matter).
  vec3 a = model_x.xyz, b = model_y.xyz, c = model_z.xyz;
  v_normal = vec3(dot(cross(b, c), nrm), dot(cross(c, a), nrm), dot(cross(a, b), nrm));
#if C3RC_TEXTURED
  v_color = vec4(1.0);
  v_uv = uv;
#else
  v_color = col;
  v_uv = vec2(0.0);
#endif
  gl_Position = viewproj * p;
  gl_Position.z -= C3RC_DEPTH_BIAS * gl_Position.w;
}
