// Position AOV: the world-space point that wins the push-back test at this pixel.
void main()
{
  fragColor = vec4(v_world, 1.0);
}
