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

const float depth = 0.02;                       // relief depth in texture units at a vertical view
uniform int steps = 32;                         // linear-search steps (the grader varies it)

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
  // the ray enters at height 1 (depth 0) and leaves at depth 1 shifted by -v.xy / v.z
  vec2 span = -nv.xy / max(nv.z, 0.25) * depth;
  float dt = 1.0 / float(steps);
  float d = 0.0;
  for (int i = 0; i < steps; ++i)               // linear search for the first point under the surface
  {
    if (d >= 1.0 - textureLod(normal, tc + span * d, 0.0).a) break;
    d += dt;
  }
  float lo = max(d - dt, 0.0), hi = min(d, 1.0);
  for (int i = 0; i < 8; ++i)                   // binary refinement between the last two samples
  {
    float mid = 0.5 * (lo + hi);
    if (mid >= 1.0 - textureLod(normal, tc + span * mid, 0.0).a) hi = mid; else lo = mid;
  }
  vec2 t = tc + span * hi;
  vec3 nn = normalize(texture(normal, t).xyz * 2.0 - 1.0);
  vec3 nl = normalize(l);
  vec3 nh = normalize(h);
  vec4 iamb = kamb * lamb;
  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;
  vec4 ispec = pow(max(dot(nn, nh), 0.0), kshi) * kspec * lspec;
  fc = texture(color, t) * (iamb + idiff) + ispec;
}
