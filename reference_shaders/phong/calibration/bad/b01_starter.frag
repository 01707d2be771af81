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

in vec4 ia;                                     // per-vertex ambient + diffuse (Gouraud)
in vec4 is;                                     // per-vertex specular (Gouraud)
in vec3 l;                                      // light vector, eye space
in vec3 n;                                      // normal, eye space
in vec3 h;                                      // half vector, eye space
in vec2 tc;

uniform sampler2D color;

out vec4 fc;

void main(void)
{
  // TODO: shade per pixel: normalise the interpolated l, n, h and light here
  fc = texture(color, tc) * ia + is;
}
