// WebGL2 ray marching of the LOD model (u8 codes from /roi?format=u8), with the renderer's camera:
// each fragment builds the ray of its pixel centre exactly as camera.js / render/src/camera.cpp do,
// clips it to the crop box, and composites front to back (opacity corrected for the step length)
// or takes the maximum.

const VS = `#version 300 es
in vec2 pos;
void main() { gl_Position = vec4(pos, 0.0, 1.0); }`;

const FS = `#version 300 es
precision highp float;
precision highp sampler3D;
uniform sampler3D vol;
uniform sampler2D lut;          // 256 x 1 RGBA32F: colour and opacity per level-0 voxel per code
uniform vec3 eye, fwd, right, up, scale;
uniform float tanHalf, orthoH, aspect;
uniform vec2 size;              // canvas pixels
uniform vec3 cropLo, cropHi;    // level-0 voxels
uniform vec3 texLo, texSpan;    // level-0 box the texture covers
uniform float stepL0;           // sample step in level-0 voxels
uniform int mip;
uniform float termination;
uniform int floatData;          // 0: u8 codes (0 blank); 1: values (NaN blank), table over [vmin, vmax]
uniform float vmin, vmax;
uniform int lutSize;
out vec4 outColor;

// The table entry for a sample s (a code in [0, 1] or a value); alpha < 0 marks blank.
vec4 entry(float s) {
  if (floatData == 0) {
    int i = int(clamp(floor(s * 255.0 + 0.5), 0.0, 255.0));
    if (i == 0) return vec4(0.0, 0.0, 0.0, -1.0);
    return texelFetch(lut, ivec2(i, 0), 0);
  }
  if (isnan(s) || s < -60000.0) return vec4(0.0, 0.0, 0.0, -1.0);
  float u = vmax > vmin ? (s - vmin) / (vmax - vmin) : (s >= vmin ? 1.0 : 0.0);
  int i = int(clamp(floor(u * float(lutSize - 1) + 0.5), 0.0, float(lutSize - 1)));
  return texelFetch(lut, ivec2(i, 0), 0);
}

void main() {
  // Pixel (i, j) counted from the top: gl_FragCoord.y = size.y - j - 0.5.
  float u = (2.0 * gl_FragCoord.x / size.x - 1.0) * aspect;
  float v = 2.0 * gl_FragCoord.y / size.y - 1.0;
  vec3 o, d;
  if (orthoH > 0.0) { o = eye + (right * u + up * v) * (0.5 * orthoH); d = fwd; }
  else { o = eye; d = normalize(fwd + (right * u + up * v) * tanHalf); }
  // Display -> level-0 voxel space.
  vec3 o0 = o / scale, d0 = d / scale;
  vec3 inv = 1.0 / d0;
  vec3 ta = (cropLo - o0) * inv, tb = (cropHi - o0) * inv;
  vec3 tmin = min(ta, tb), tmax = max(ta, tb);
  float t0 = max(max(max(tmin.x, tmin.y), tmin.z), 0.0);
  float t1 = min(min(tmax.x, tmax.y), tmax.z);
  if (!(t1 > t0)) { outColor = vec4(0.0); return; }
  float len0 = length(d0);
  float dt = stepL0 / len0;
  vec3 acc = vec3(0.0);
  float trans = 1.0;
  float best = -1.0e30;
  vec3 bestColor = vec3(0.0);
  for (int k = 0; k < 4096; ++k) {
    float ta0 = t0 + float(k) * dt;
    if (ta0 >= t1) break;
    float tb0 = min(t1, ta0 + dt);
    vec3 p = o0 + d0 * (0.5 * (ta0 + tb0));
    float c = texture(vol, (p - texLo) / texSpan).r;
    if (mip == 1) {
      if (entry(c).a >= 0.0 && c > best) best = c;
      continue;
    }
    vec4 e = entry(c);
    if (e.a <= 0.0) continue;
    float l = (tb0 - ta0) * len0;
    float a = e.a >= 1.0 ? 1.0 : 1.0 - pow(1.0 - e.a, l);
    acc += trans * a * e.rgb;
    trans *= 1.0 - a;
    if (trans < termination) break;
  }
  if (mip == 1) {
    if (best <= -1.0e30) { outColor = vec4(0.0); return; }
    outColor = vec4(entry(best).rgb, 1.0);
    return;
  }
  outColor = vec4(acc, 1.0 - trans);
}`;

export class VolumeView {
  constructor(canvas) {
    this.canvas = canvas;
    const gl = canvas.getContext('webgl2', { preserveDrawingBuffer: true, premultipliedAlpha: false, alpha: true });
    if (!gl) throw new Error('this browser has no WebGL2');
    this.gl = gl;
    const sh = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const prog = gl.createProgram();
    gl.attachShader(prog, sh(gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
    this.prog = prog;
    const buf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    this.vao = gl.createVertexArray();
    gl.bindVertexArray(this.vao);
    const loc = gl.getAttribLocation(prog, 'pos');
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 2, gl.FLOAT, false, 0, 0);
    this.volTex = gl.createTexture();
    this.lutTex = gl.createTexture();
    this.model = null;
  }

  // model: {codes: Uint8Array (u8) or half: Uint16Array (float), shape: [nx, ny, nz],
  //         box0: [[x0,x1],[y0,y1],[z0,z1]], level}
  setModel(model) {
    const gl = this.gl;
    gl.bindTexture(gl.TEXTURE_3D, this.volTex);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    if (model.half)
      gl.texImage3D(gl.TEXTURE_3D, 0, gl.R16F, model.shape[0], model.shape[1], model.shape[2], 0, gl.RED,
                    gl.HALF_FLOAT, model.half);
    else
      gl.texImage3D(gl.TEXTURE_3D, 0, gl.R8, model.shape[0], model.shape[1], model.shape[2], 0, gl.RED,
                    gl.UNSIGNED_BYTE, model.codes);
    for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) gl.texParameteri(gl.TEXTURE_3D, p, gl.LINEAR);
    for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T, gl.TEXTURE_WRAP_R])
      gl.texParameteri(gl.TEXTURE_3D, p, gl.CLAMP_TO_EDGE);
    this.model = model;
  }

  // table: RGBA32F entries (256 for u8 codes; any size for float models over [vmin, vmax]).
  setTable(table, vmin, vmax) {
    const gl = this.gl;
    this.lutSize = table.length / 4;
    this.vmin = vmin;
    this.vmax = vmax;
    gl.bindTexture(gl.TEXTURE_2D, this.lutTex);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA32F, this.lutSize, 1, 0, gl.RGBA, gl.FLOAT, table);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
  }

  // frame: {eye, forward, right, trueUp}, view: {fov, ortho}, crop: [[lo, hi] x3], mode, step (LOD voxels)
  draw(view, fr, crop, mode, step, termination) {
    const gl = this.gl, m = this.model;
    const w = this.canvas.width, h = this.canvas.height;
    gl.viewport(0, 0, w, h);
    gl.clearColor(0, 0, 0, 0);
    gl.clear(gl.COLOR_BUFFER_BIT);
    if (!m) return;
    gl.useProgram(this.prog);
    const U = (n) => gl.getUniformLocation(this.prog, n);
    gl.uniform3fv(U('eye'), view.eye);
    gl.uniform3fv(U('fwd'), fr.forward);
    gl.uniform3fv(U('right'), fr.right);
    gl.uniform3fv(U('up'), fr.trueUp);
    gl.uniform3fv(U('scale'), [1, 1, 1]);
    gl.uniform1f(U('tanHalf'), Math.tan((view.fov * Math.PI) / 360));
    gl.uniform1f(U('orthoH'), view.ortho || 0);
    gl.uniform1f(U('aspect'), w / h);
    gl.uniform2f(U('size'), w, h);
    gl.uniform3f(U('cropLo'), crop[0][0], crop[1][0], crop[2][0]);
    gl.uniform3f(U('cropHi'), crop[0][1], crop[1][1], crop[2][1]);
    const f = 2 ** m.level;
    gl.uniform3f(U('texLo'), m.box0[0][0], m.box0[1][0], m.box0[2][0]);
    gl.uniform3f(U('texSpan'), m.shape[0] * (m.flat[0] ? 1 : f), m.shape[1] * (m.flat[1] ? 1 : f),
                 m.shape[2] * (m.flat[2] ? 1 : f));
    gl.uniform1f(U('stepL0'), step * f);
    gl.uniform1i(U('mip'), mode === 'mip' ? 1 : 0);
    gl.uniform1f(U('termination'), termination);
    gl.uniform1i(U('floatData'), m.half ? 1 : 0);
    gl.uniform1f(U('vmin'), this.vmin || 0);
    gl.uniform1f(U('vmax'), this.vmax || 1);
    gl.uniform1i(U('lutSize'), this.lutSize || 256);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_3D, this.volTex);
    gl.uniform1i(U('vol'), 0);
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D, this.lutTex);
    gl.uniform1i(U('lut'), 1);
    gl.bindVertexArray(this.vao);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  }
}
