#version 410 core
// ggsample09 vertex shader, atlas variant: identical to ggsample09.vert except gl_Position,
// which places each vertex at its texture coordinate (a texture-space case, kind = "atlas").
// Outputs l and h are in tangent space; the tangent degenerates at the poles.

uniform vec3 lightDirection = vec3(4.0, 5.0, 6.0);   // eye space; the course's value (cases may move it)

in vec4 pv;                 // position (location 0)
in vec4 nv;                 // normal
in vec2 tv;                 // texture coordinate

uniform mat4 mw;            // model-view
uniform mat4 mc;            // model-view-projection
uniform mat4 mg;            // normal matrix

out vec3 l;                 // light vector, tangent space
out vec3 h;                 // half vector, tangent space
out vec2 tc;                // texture coordinate

void main(void)
{
  vec3 n = normalize((mg * nv).xyz);
  vec3 t = normalize(vec3(n.z, 0.0, -n.x));
  vec3 b = cross(n, t);
  mat3 m = transpose(mat3(t, b, n));

  vec4 p = mw * pv;
  vec3 v = -m * normalize(p.xyz / p.w);

  l = normalize(m * lightDirection);
  h = normalize(l + v);
  tc = tv;

  gl_Position = vec4(tv * 2.0 - 1.0, 0.0, 1.0);   // texture space: the atlas case (docs/TRADEOFF.md)
}
