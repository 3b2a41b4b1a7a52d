// What the forward phase compares against: the distance to a lamp (lamp.w = 1), or the depth along a
// sun's light (0 nearest the sun), kept as a float colour.
void main()
{
  fragColor = vec4(lamp.w > 0.5 ? distance(v_world, lamp.xyz) : gl_FragCoord.z, 0.0, 0.0, 1.0);
}
