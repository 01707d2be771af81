#version 410 core

// light
const vec4 lamb   = vec4(0.2, 0.2, 0.2, 1.0);   // ambient intensity
const vec4 ldiff  = vec4(1.0, 1.0, 1.0, 0.0);   // diffuse intensity
const vec4 lspec  = vec4(1.0, 1.0, 1.0, 0.0);   // specular intensity

// material
const vec4 kamb   = vec4(0.6, 0.6, 0.6, 1.0);   // ambient reflectance
const vec4 kdiff  = vec4(0.6, 0.6, 0.6, 1.0);   // diffuse reflectance
const vec4 kspec  = vec4(0.4, 0.4, 0.4, 1.0);   // specular reflectance
const float kshi  = 40.0;                       // shininess

const float hscale = 0.015;                     // parallax scale (texture units per unit height)
const float hbias  = 0.0075;                    // parallax bias

in vec3 l;                                      // light vector (tangent space)
in vec3 h;                                      // half vector (tangent space)
in vec2 tc;                                     // texture coordinate
in vec3 v;                                      // view vector (tangent space)

uniform sampler2D color;                        // colour map
uniform sampler2D normal;                       // normal map; height in alpha

out vec4 fc;

void main(void)
{
  vec3 nv = normalize(v);
  float hgt = texture(normal, tc).a * hscale - hbias;
  vec2 t = tc + hgt * nv.xy;                    // offset limiting: no division by v.z
  vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);
  vec3 nl = normalize(l);
  vec3 nh = normalize(h);
  vec4 iamb = kamb * lamb;
  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;
  vec4 ispec = pow(max(dot(nn, nh), 0.0), kshi) * kspec * lspec;
  fc = texture(color, t) * (iamb + idiff) + ispec;
}
