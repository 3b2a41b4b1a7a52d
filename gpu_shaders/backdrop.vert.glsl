// The headless backdrop (core/backdrop.py): a diffuse mesh's corners, placed by model (its object's
// matrix and the batch's rigid motion since it was built, into the frame's relative coordinates, in
// which the points are shaded) and drawn by the frame's viewproj.
void main()
{
  v_pos = (model * vec4(pos, 1.0)).xyz;
  v_normal = transpose(inverse(mat3(model))) * nrm;  // normals under a non-uniform scale too
#if C3RC_TEXTURED
  v_color = vec4(1.0);
  v_uv = uv;
#else
  v_color = col;
  v_uv = vec2(0.0);
#endif
  gl_Position = frame.viewproj * vec4(v_pos, 1.0);
}
