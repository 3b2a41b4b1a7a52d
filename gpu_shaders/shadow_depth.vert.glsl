// A tile of the shadow atlas: an occluder in the lamp's view (core/shadows.py).
void main()
{
  v_world = pos;
  gl_Position = viewproj * vec4(pos, 1.0);
}
