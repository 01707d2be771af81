#version 410 core
// Per-vertex (Gouraud) lighting for the starter, and eye-space l, n, h for per-pixel shading.

uniform vec3 lightDirection = vec3(4.0, 5.0, 6.0);   // eye space

const vec4 lamb   = vec4(0.2, 0.2, 0.2, 1.0);
const vec4 ldiff  = vec4(1.0, 1.0, 1.0, 0.0);
const vec4 lspec  = vec4(1.0, 1.0, 1.0, 0.0);
const vec4 kamb   = vec4(0.6, 0.6, 0.6, 1.0);
const vec4 kdiff  = vec4(0.6, 0.6, 0.6, 1.0);
const vec4 kspec  = vec4(0.4, 0.4, 0.4, 1.0);
const float kshi  = 40.0;

in vec4 pv;
in vec4 nv;
in vec2 tv;

uniform mat4 mw;
uniform mat4 mc;
uniform mat4 mg;

out vec4 ia;                // Gouraud ambient + diffuse
out vec4 is;                // Gouraud specular
out vec3 l;                 // light vector, eye space
out vec3 n;                 // normal, eye space
out vec3 h;                 // half vector, eye space
out vec2 tc;

void main(void)
{
  vec4 p = mw * pv;
  vec3 v = -normalize(p.xyz / p.w);
  n = normalize((mg * nv).xyz);
  l = normalize(lightDirection);
  h = normalize(l + v);
  ia = kamb * lamb + max(dot(n, l), 0.0) * kdiff * ldiff;
  is = pow(max(dot(n, h), 0.0), kshi) * kspec * lspec;
  tc = tv;
  gl_Position = mc * pv;
}
