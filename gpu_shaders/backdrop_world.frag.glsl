// The world image where no surface is, as Cycles' camera rays see it: each pixel's view direction
// (through inv_viewproj) in the equirectangular image as the reflections read it.
void main()
{
  vec4 a = inv_viewproj * vec4(v_ndc, -1.0, 1.0), b = inv_viewproj * vec4(v_ndc, 1.0, 1.0);
  vec3 color = c3rc_environment_image(normalize(b.xyz / b.w - a.xyz / a.w));
  fragColor = vec4(c3rc_display(color), 1.0);
}
