// The sun's shadow map: an occluder's position in the light's orthographic clip space.
void main()
{
  gl_Position = viewproj * vec4(pos, 1.0);
}
