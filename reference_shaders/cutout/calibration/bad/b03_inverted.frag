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

in vec3 l;                                      // light vector (tangent space)
in vec3 h;                                      // half vector (tangent space)
in vec2 tc;                                     // texture coordinate

uniform sampler2D color;                        // colour map; alpha below 0.5 is a hole

out vec4 fc;

void main(void)
{
  vec4 c = texture(color, tc);
  if (c.a >= 0.5) discard;

  vec3 nl = normalize(l);
  vec3 nh = normalize(h);
  vec4 iamb = kamb * lamb;
  vec4 idiff = max(nl.z, 0.0) * kdiff * ldiff;
  vec4 ispec = pow(max(nh.z, 0.0), kshi) * kspec * lspec;
  fc = c * (iamb + idiff) + ispec;
}
