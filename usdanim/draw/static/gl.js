// usdanim draw: WebGL2 rendering with exact pinhole cameras (K + camera-to-world in OpenCV axes, stage frame).
// A camera is {intrinsics: [[fx,0,cx],[0,fy,cy],[0,0,1]], camera_to_world: 4x4 rows, image_size: [w, h]}.
(() => {
"use strict";

const Cam = {
  // world -> OpenCV camera (4x4 rows) of a rigid camera_to_world
  worldToCamera(C) {
    const R = [[C[0][0], C[1][0], C[2][0]], [C[0][1], C[1][1], C[2][1]], [C[0][2], C[1][2], C[2][2]]];
    const t = [C[0][3], C[1][3], C[2][3]];
    const m = [];
    for (let i = 0; i < 3; i++) m.push([R[i][0], R[i][1], R[i][2], -(R[i][0] * t[0] + R[i][1] * t[1] + R[i][2] * t[2])]);
    m.push([0, 0, 0, 1]);
    return m;
  },
  // pixel (u, v) of world point p, or null behind the camera
  project(cam, p) {
    const m = Cam.worldToCamera(cam.camera_to_world), K = cam.intrinsics;
    const x = m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + m[0][3];
    const y = m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + m[1][3];
    const z = m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + m[2][3];
    if (z < 0.02) return null;
    return [K[0][0] * x / z + K[0][1] * y / z + K[0][2], K[1][1] * y / z + K[1][2]];
  },
  // clip = P * F * W2C as a column-major Float32Array (F: OpenCV axes -> GL axes, y up and z backward)
  viewProjection(cam, near = 0.05, far = 80) {
    const [w, h] = cam.image_size, K = cam.intrinsics;
    const fx = K[0][0], fy = K[1][1], cx = K[0][2], cy = K[1][2], s = K[0][1];
    const P = [
      [2 * fx / w, -2 * s / w, 1 - 2 * cx / w, 0],
      [0, 2 * fy / h, 2 * cy / h - 1, 0],
      [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
      [0, 0, -1, 0],
    ];
    const W = Cam.worldToCamera(cam.camera_to_world);
    const FW = [W[0], W[1].map((v) => -v), W[2].map((v) => -v), W[3]];
    const out = new Float32Array(16);
    for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) {
      let a = 0;
      for (let k = 0; k < 4; k++) a += P[i][k] * FW[k][j];
      out[j * 4 + i] = a;
    }
    return out;
  },
  // camera_to_world looking from eye to target (x right, y down, z forward), as usdanim's demo camera
  lookAt(eye, target) {
    const f = norm(sub(target, eye)), r = norm(cross(f, [0, 1, 0])), d = cross(f, r);
    return [[r[0], d[0], f[0], eye[0]], [r[1], d[1], f[1], eye[1]], [r[2], d[2], f[2], eye[2]], [0, 0, 0, 1]];
  },
};

function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm(a) { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }

const VERT = `#version 300 es
in vec3 position; in vec4 colour;
uniform mat4 viewProj; uniform float depthPush;
out vec4 vColour; out vec3 vWorld;
void main() {
  vColour = colour; vWorld = position;
  gl_Position = viewProj * vec4(position, 1.0);
  gl_Position.z += depthPush * gl_Position.w;
}`;
const FRAG = `#version 300 es
precision highp float;
in vec4 vColour; in vec3 vWorld;
uniform int shade; uniform vec4 tint;
out vec4 outColour;
void main() {
  vec4 c = shade == 2 ? tint : vColour;
  if (shade >= 1) {  // facet lighting from screen-space derivatives (the body has no normals to send)
    vec3 n = normalize(cross(dFdx(vWorld), dFdy(vWorld)));
    float l = 0.45 + 0.55 * abs(dot(n, normalize(vec3(0.3, 0.9, 0.4))));
    c = vec4(c.rgb * l, c.a);
  }
  outColour = c;
}`;

class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: false, premultipliedAlpha: false, preserveDrawingBuffer: true });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    this.program = this._program(VERT, FRAG);
    this.loc = {
      position: gl.getAttribLocation(this.program, "position"),
      colour: gl.getAttribLocation(this.program, "colour"),
      viewProj: gl.getUniformLocation(this.program, "viewProj"),
      depthPush: gl.getUniformLocation(this.program, "depthPush"),
      shade: gl.getUniformLocation(this.program, "shade"),
      tint: gl.getUniformLocation(this.program, "tint"),
    };
    this.meshes = {};
  }
  _program(vs, fs) {
    const gl = this.gl, p = gl.createProgram();
    for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      gl.attachShader(p, s);
    }
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    return p;
  }
  // a mesh from the server's blob: "UAM1", V, F, float32 positions, uint8 RGBA, uint32 indices
  addBlob(name, buffer) {
    const view = new DataView(buffer);
    const magic = String.fromCharCode(...new Uint8Array(buffer, 0, 4));
    if (magic !== "UAM1") throw new Error("not a mesh blob");
    const nv = view.getUint32(4, true), nf = view.getUint32(8, true);
    const positions = new Float32Array(buffer, 12, nv * 3);
    const colours = new Uint8Array(buffer, 12 + nv * 12, nv * 4);
    const indices = new Uint32Array(buffer, 12 + nv * 16, nf * 3);
    this.addMesh(name, positions, colours, indices, false);
  }
  addMesh(name, positions, colours, indices, dynamic) {
    const gl = this.gl, vao = gl.createVertexArray();
    gl.bindVertexArray(vao);
    const pb = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, pb);
    gl.bufferData(gl.ARRAY_BUFFER, positions, dynamic ? gl.DYNAMIC_DRAW : gl.STATIC_DRAW);
    gl.enableVertexAttribArray(this.loc.position);
    gl.vertexAttribPointer(this.loc.position, 3, gl.FLOAT, false, 0, 0);
    const cb = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, cb);
    gl.bufferData(gl.ARRAY_BUFFER, colours, gl.STATIC_DRAW);
    gl.enableVertexAttribArray(this.loc.colour);
    gl.vertexAttribPointer(this.loc.colour, 4, gl.UNSIGNED_BYTE, true, 0, 0);
    const ib = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, ib);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, indices, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    this.meshes[name] = { vao, pb, count: indices.length, vertices: positions.length / 3 };
  }
  updatePositions(name, positions) {
    const gl = this.gl, m = this.meshes[name];
    gl.bindBuffer(gl.ARRAY_BUFFER, m.pb);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, positions);
  }
  // layers: [{mesh, shade (0 colours, 1 lit colours, 2 lit tint), tint, depthOnly, depthPush, blend}]
  draw(cam, layers, clear) {
    const gl = this.gl, [w, h] = cam.image_size;
    if (this.canvas.width !== w || this.canvas.height !== h) { this.canvas.width = w; this.canvas.height = h; }
    gl.viewport(0, 0, w, h);
    gl.clearColor(...clear);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.useProgram(this.program);
    gl.uniformMatrix4fv(this.loc.viewProj, false, Cam.viewProjection(cam));
    for (const layer of layers) {
      const m = this.meshes[layer.mesh];
      if (!m) continue;
      gl.colorMask(!layer.depthOnly, !layer.depthOnly, !layer.depthOnly, !layer.depthOnly);
      if (layer.blend) { gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA); gl.depthMask(false); }
      gl.uniform1f(this.loc.depthPush, layer.depthPush || 0);
      gl.uniform1i(this.loc.shade, layer.shade || 0);
      gl.uniform4fv(this.loc.tint, layer.tint || [1, 1, 1, 1]);
      gl.bindVertexArray(m.vao);
      gl.drawElements(gl.TRIANGLES, m.count, gl.UNSIGNED_INT, 0);
      gl.disable(gl.BLEND);
      gl.depthMask(true);
    }
    gl.colorMask(true, true, true, true);
    gl.bindVertexArray(null);
  }
}

// Linear blend skinning of the avatar's body: v' = sum_j w_j (R_j (v - b_j) + p_j); pose = [qx,qy,qz,qw,px,py,pz] per joint
function skin(body, poses, frame, joints, out) {
  const base = frame * joints * 7, P = body.points, B = body.bind, J = body.joints, W = body.weights;
  const nv = P.length / 3;
  for (let i = 0; i < nv; i++) {
    let x = 0, y = 0, z = 0;
    for (let c = 0; c < 2; c++) {
      const j = J[i * 2 + c], w = W[i * 2 + c];
      if (w === 0) continue;
      const o = base + j * 7;
      const qx = poses[o], qy = poses[o + 1], qz = poses[o + 2], qw = poses[o + 3];
      const vx = P[i * 3] - B[j * 3], vy = P[i * 3 + 1] - B[j * 3 + 1], vz = P[i * 3 + 2] - B[j * 3 + 2];
      // rotate v by q: v + 2 q_w (q × v) + 2 q × (q × v)
      const tx = 2 * (qy * vz - qz * vy), ty = 2 * (qz * vx - qx * vz), tz = 2 * (qx * vy - qy * vx);
      const rx = vx + qw * tx + (qy * tz - qz * ty), ry = vy + qw * ty + (qz * tx - qx * tz), rz = vz + qw * tz + (qx * ty - qy * tx);
      x += w * (rx + poses[o + 4]); y += w * (ry + poses[o + 5]); z += w * (rz + poses[o + 6]);
    }
    out[i * 3] = x; out[i * 3 + 1] = y; out[i * 3 + 2] = z;
  }
  return out;
}

window.UsdanimGL = { Cam, Renderer, skin, sub, cross, norm };
})();
