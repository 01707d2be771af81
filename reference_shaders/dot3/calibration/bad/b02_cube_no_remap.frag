#version 410 core

// light
const vec4 lamb   = vec4(0.2, 0.2, 0.2, 1.0);   // ambient intensity
const vec4 ldiff  = vec4(1.0, 1.0, 1.0, 0.0);   // diffuse intensity

// material
const vec4 kamb   = vec4(0.6, 0.6, 0.6, 1.0);   // ambient reflectance
const vec4 kdiff  = vec4(0.6, 0.6, 0.6, 1.0);   // diffuse reflectance

// interpolated vertex outputs (tangent space)
in vec3 l;                                      // light vector, unnormalised
in vec2 tc;                                     // texture coordinate

// samplers
uniform sampler2D normal;                       // normal map (xyz: normal * 0.5 + 0.5, w: height)
uniform samplerCube ncube;                      // normalization cube map (rgb: direction * 0.5 + 0.5)
uniform sampler2D color;                        // colour map

// fragment colour
out vec4 fc;

void main(void)
{
  // both vectors from textures, remapped from [0,1] to [-1,1]
  vec3 nn = texture(normal, tc).xyz * 2.0 - 1.0;  // the bumped normal
  vec3 nl = texture(ncube, l).xyz;                // cube map fetched without the remap

  vec4 iamb = kamb * lamb;
  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;

  fc = texture(color, tc) * (iamb + idiff);
}
