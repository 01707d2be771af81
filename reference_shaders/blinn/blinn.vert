#version 410 core
// Blinn's bump mapping: the surface frame (N, u, v) and the lighting vectors, all in eye space.
// u is the tangent (direction of increasing s), v = N x u the bitangent, as in ggsample09;
// the frame degenerates at the poles.

uniform vec3 lightDirection = vec3(4.0, 5.0, 6.0);   // eye space; the course's value (cases may move it)

in vec4 pv;                 // position (location 0)
in vec4 nv;                 // normal
in vec2 tv;                 // texture coordinate

uniform mat4 mw;            // model-view
uniform mat4 mc;            // model-view-projection
uniform mat4 mg;            // normal matrix

out vec3 n;                 // surface normal N, eye space
out vec3 u;                 // tangent-space basis vector u (tangent), eye space
out vec3 v;                 // tangent-space basis vector v (bitangent), eye space
out vec3 l;                 // light vector, eye space
out vec3 h;                 // half vector, eye space
out vec2 tc;                // texture coordinate

void main(void)
{
  n = normalize((mg * nv).xyz);
  u = normalize(vec3(n.z, 0.0, -n.x));
  v = cross(n, u);

  vec4 p = mw * pv;
  l = normalize(lightDirection);
  h = normalize(l - normalize(p.xyz / p.w));
  tc = tv;

  gl_Position = mc * pv;
}
