void main()
{
  fragColor = v_out;
}
