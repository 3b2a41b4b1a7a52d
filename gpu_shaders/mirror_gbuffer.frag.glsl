// w: 1 where a reflector is (2 where it is seen from behind: winding, as core/c3rc.py decides a
// camera's side), its two-sidedness in the normal's w; the triangle's own normal (unnormalised,
// either sign) from the position's screen derivatives, constant over it, with the triangle's bound on
// the elevation at which it sees a mirror (mirror_horizon.comp.glsl) in w.
void main()
{
  out_position = vec4(v_pos, gl_FrontFacing ? 1.0 : 2.0);
  out_normal = vec4(normalize(v_normal), v_sided);
  out_face = vec4(cross(dFdx(v_pos), dFdy(v_pos)), v_elev);
}
