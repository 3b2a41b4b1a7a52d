// The reflectors' nearest surface per pixel, for the second hits (forward_self.comp.glsl): where it
// is, relative to the frame's origin, and its smooth normal.
void main()
{
  v_pos = pos - origin.xyz;
  v_normal = nrm;
  v_elev = elev;
  gl_Position = viewproj * vec4(pos, 1.0);
}
