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

// interpolated vertex outputs (tangent space)
in vec3 l;                                      // light vector
in vec3 h;                                      // half vector
in vec2 tc;                                     // texture coordinate

// samplers
uniform sampler2D color;                        // colour map
uniform sampler2D normal;                       // normal map (xyz: normal * 0.5 + 0.5, w: height)

// fragment colour
out vec4 fc;

void main(void)
{
  // tangent-space normal from the normal map, remapped from [0,1] to [-1,1]
  vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);
  vec3 nl = normalize(h);
  vec3 nh = normalize(l);

  vec4 iamb = kamb * lamb;
  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;
  vec4 ispec = pow(max(dot(nn, nh), 0.0), kshi) * kspec * lspec;

  fc = texture(color, tc) * (iamb + idiff) + step(texture(normal, tc).w, 0.0) * ispec;
}
