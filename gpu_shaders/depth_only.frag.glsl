void main()
{
  fragColor = color;
}
