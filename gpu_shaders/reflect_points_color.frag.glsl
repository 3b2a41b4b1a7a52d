void main()
{
  fragColor = vec4(v_color.rgb, 1.0);
}
