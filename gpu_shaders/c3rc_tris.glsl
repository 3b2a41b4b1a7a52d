// The construction's mesh table (gpu/construct.py, tris_tex): 6 texels a triangle, 2^TRI_SHIFT
// triangles a row; texels 0-2 its corners relative to the mesh's centre (w of the first: 1 when
// degenerate), 3-5 their smooth normals. Shared by c3rc_construct and c3rc_screen_share.

vec4 tri_texel(int i, int k)
{
  return texelFetch(tris_tex, ivec2((i & ((1 << TRI_SHIFT) - 1)) * 6 + k, i >> TRI_SHIFT), 0);
}
