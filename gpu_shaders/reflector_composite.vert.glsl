// The batch holds the reflector where it was built: viewproj and model include its rigid motion
// since (depth_only's viewproj is the same product, so the depths meet).
void main()
{
  v_world = (model * vec4(pos, 1.0)).xyz;
  v_normal = mat3(model) * nrm;
  gl_Position = viewproj * vec4(pos, 1.0);
  gl_Position.z -= surface.params.w * gl_Position.w;  // a small bias so the reflector passes against its own depth
}
