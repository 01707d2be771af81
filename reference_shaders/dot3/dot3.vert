#version 410 core
// Dot3 bump mapping: the light vector of a point light in tangent space, NOT normalised.
// The fragment shader normalises the interpolated vector with the normalization cube map.
// The tangent frame is ggsample09's; it degenerates at the poles.

uniform vec3 lightPosition = vec3(4.0, 5.0, 6.0);    // eye space, a point light (cases may move it)

in vec4 pv;                 // position (location 0)
in vec4 nv;                 // normal
in vec2 tv;                 // texture coordinate

uniform mat4 mw;            // model-view
uniform mat4 mc;            // model-view-projection
uniform mat4 mg;            // normal matrix

out vec3 l;                 // light vector, tangent space, unnormalised
out vec2 tc;                // texture coordinate

void main(void)
{
  vec3 n = normalize((mg * nv).xyz);
  vec3 t = normalize(vec3(n.z, 0.0, -n.x));
  vec3 b = cross(n, t);
  mat3 m = transpose(mat3(t, b, n));

  vec4 p = mw * pv;
  l = m * (lightPosition - p.xyz / p.w);
  tc = tv;

  gl_Position = mc * pv;
}
