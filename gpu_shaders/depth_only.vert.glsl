// Depth of the scene's meshes, so reflections show only where the reflector itself is visible.
void main()
{
  gl_Position = viewproj * vec4(pos, 1.0);
}
