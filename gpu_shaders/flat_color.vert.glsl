// Positions are given in clip space: used for overlays and for the GPU smoke test.
void main()
{
  gl_Position = vec4(pos, 0.0, 1.0);
}
