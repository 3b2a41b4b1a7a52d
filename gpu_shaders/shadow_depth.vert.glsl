// A tile of the shadow atlas: an occluder in the lamp's view (core/shadows.py).
void main()
{
  vec4 p = vec4(pos, 1.0);
  v_world = vec3(dot(model_x, p), dot(model_y, p), dot(model_z, p));
  gl_Position = viewproj * vec4(pos, 1.0);
}
