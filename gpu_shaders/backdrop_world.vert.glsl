// The backdrop's world: one triangle over the whole view (corners in pos), drawn first, untested.
void main()
{
  v_ndc = pos;
  gl_Position = vec4(pos, 0.0, 1.0);
}
