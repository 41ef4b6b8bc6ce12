#version 120
attribute vec3 a_pos;
attribute vec4 a_col;
uniform mat4 u_mvp;
varying vec2 v_uv;
void main() { v_uv = a_col.xy; gl_Position = u_mvp * vec4(a_pos, 1.0); }
