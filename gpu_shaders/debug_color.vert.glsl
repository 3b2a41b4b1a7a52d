// Debug views: world-space lines and triangles with a colour per vertex.
void main()
{
  v_color = color;
  gl_Position = viewproj * vec4(pos, 1.0);
  // Pull debug geometry slightly towards the viewer so it wins the depth test on the surface it marks.
  gl_Position.z -= depth_bias * gl_Position.w;
}
