#version 120
varying vec3 v_nrm;
varying vec3 v_pos;
uniform vec3 u_color;
uniform vec3 u_eye;
uniform vec3 u_light0;
uniform vec3 u_light1;
void main() {
  vec3 n = normalize(v_nrm);
  vec3 v = normalize(u_eye - v_pos);
  if (dot(n, v) < 0.0) n = -n;
  float d0 = max(dot(n, u_light0), 0.0);
  float d1 = max(dot(n, u_light1), 0.0);
  float hemi = 0.5 + 0.5 * n.y;
  vec3 h = normalize(u_light0 + v);
  float spec = pow(max(dot(n, h), 0.0), 24.0) * 0.12;
  float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.10;
  vec3 c = u_color * (0.22 + 0.18 * hemi + 0.62 * d0 + 0.22 * d1) + vec3(spec + rim);
  gl_FragColor = vec4(c, 1.0);
}
