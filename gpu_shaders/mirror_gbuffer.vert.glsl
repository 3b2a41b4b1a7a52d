// The reflectors' nearest surface per pixel, for the second hits (forward_self.comp.glsl): where it
// is, relative to the frame's origin, and its smooth normal. The batch holds the mesh where it was
// built: viewproj and model include its rigid motion since (a move uploads these, not the mesh).
void main()
{
  v_pos = (model * vec4(pos, 1.0)).xyz;
  v_normal = mat3(model) * nrm;
  v_elev = elev;
  v_sided = sided;
  gl_Position = viewproj * vec4(pos, 1.0);
}
