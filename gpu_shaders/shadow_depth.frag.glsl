// Depth along the light (0 nearest the sun), kept as a float colour so the forward phase can read it.
void main()
{
  fragColor = vec4(gl_FragCoord.z, 0.0, 0.0, 1.0);
}
