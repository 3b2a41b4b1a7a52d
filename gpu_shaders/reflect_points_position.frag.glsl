// Position AOV: the world-space point that wins the push-back test at this pixel; alpha 2 where it is a
// reflector's own point (self-reflection), 1 elsewhere, as the compute path's position image.
void main()
{
  fragColor = vec4(v_world, v_color.a);
}
