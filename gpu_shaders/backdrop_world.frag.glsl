// The world image where no surface is, as Cycles' camera rays see it: each pixel's view direction
// (through inv_viewproj) in the equirectangular image as the reflections read it. C3RC_OUTPUT as the
// composite's.
void main()
{
  vec4 a = inv_viewproj * vec4(v_ndc, -1.0, 1.0), b = inv_viewproj * vec4(v_ndc, 1.0, 1.0);
  vec3 color = c3rc_environment_image(normalize(b.xyz / b.w - a.xyz / a.w));
#if C3RC_OUTPUT == 2
  color = view_transform(color);
#elif C3RC_OUTPUT == 1
  color = linear_to_srgb(color);
#endif
  fragColor = vec4(color, 1.0);
}
