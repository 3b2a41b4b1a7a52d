void main()
{
  v_world = pos;
  v_normal = nrm;
  gl_Position = viewproj * vec4(pos, 1.0);
  gl_Position.z -= params.w * gl_Position.w;  // a small bias so the reflector passes against its own depth
}
