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

const vec2 texel = vec2(1.0 / 1024.0, 1.0 / 512.0);  // one texel of the height map
const float strength = 6.0;                          // emboss gain

in vec3 l;                                      // light vector (tangent space)
in vec3 h;                                      // half vector (tangent space)
in vec2 tc;                                     // texture coordinate

uniform sampler2D color;                        // colour map
uniform sampler2D height;                       // height map (grey)

out vec4 fc;

void main(void)
{
  vec3 nl = normalize(l);
  vec4 iamb = kamb * lamb;
  // TODO: emboss: compare the height here with the height one texel towards the light
  float bump = 0.0;
  vec4 idiff = max(nl.z + bump, 0.0) * kdiff * ldiff;
  fc = texture(color, tc) * (iamb + idiff);
}
