void main()
{
  fragColor = v_color;
}
