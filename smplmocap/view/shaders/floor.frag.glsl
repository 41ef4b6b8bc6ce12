#version 120
varying vec3 v_pos;
uniform vec3 u_center;
uniform float u_radius;
uniform vec3 u_bg;
uniform vec3 u_floor;
float gridline(vec2 p, float spacing) {
  vec2 q = p / spacing;
  vec2 w = fwidth(q);
  vec2 g = abs(fract(q - 0.5) - 0.5) / max(w, vec2(1e-4));
  return 1.0 - min(min(g.x, g.y), 1.0);
}
void main() {
  vec2 p = v_pos.xz;
  float fine = gridline(p, 0.25) * 0.35;
  float major = gridline(p, 1.0) * 0.8;
  vec3 c = mix(u_floor, vec3(0.50, 0.52, 0.55), max(fine, major));
  float r = length(v_pos.xz - u_center.xz) / u_radius;
  gl_FragColor = vec4(mix(c, u_bg, smoothstep(0.55, 1.0, r)), 1.0);
}
