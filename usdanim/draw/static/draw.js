// usdanim draw: the page. Strokes are drawn in image pixels of the current view's camera and sent on release;
// the server recognises them with usdanim sketch's code and answers with the motion and its 3D path.
"use strict";
const { Cam, Renderer, skin } = window.UsdanimGL;
const $ = (id) => document.getElementById(id);
const S = {
  state: null, strokes: [], viewId: "3d", cam: null, cam3d: null, orbit: null, drawing: null, nav: null,
  anim: null, body: null, bodyPositions: null, playing: false, frame: 0, playStart: 0, firstFrameAt: null,
  stats: { labelMs: [], animateMs: null, ready: false, errors: [] },
};
window.usdanim = S;
const renderer = new Renderer($("gl"));
const ink = $("ink"), ctx = ink.getContext("2d");

async function api(method, path, body) {
  const opts = { method, headers: {} };
  if (body !== undefined) { opts.body = JSON.stringify(body); opts.headers["Content-Type"] = "application/json"; }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({ error: `HTTP ${r.status}` }));
  if (!r.ok) throw new Error(data.error || `HTTP ${r.status}`);
  return data;
}
function say(text, error = false) {
  const el = $("status");
  el.textContent = text;
  el.className = error ? "error" : "";
  if (error) S.stats.errors.push(text);
}

// ---- views ---------------------------------------------------------------------------------------------------
function currentCamera() { return S.viewId === "3d" ? S.cam3d : S.state.photos.find((p) => p.id === S.viewId); }
function selectView(id, camera) {
  S.viewId = id;
  if (id === "3d" && camera) { S.cam3d = camera; S.orbit = null; }
  S.cam = currentCamera();
  const photo = $("photo");
  if (id === "3d") { photo.style.display = "none"; }
  else {
    photo.style.display = "";
    const k = id.split(":")[1];
    if (photo.dataset.view !== id) { photo.src = `api/photos/${k}/full.jpg`; photo.dataset.view = id; }
  }
  for (const t of document.querySelectorAll("#filmstrip .tile")) t.classList.toggle("selected", t.dataset.view === id);
  layout();
  render();
}
function layout() {
  const box = $("view").getBoundingClientRect(), [w, h] = S.cam.image_size;
  const scale = Math.min(box.width / w, box.height / h);
  for (const el of [$("photo"), $("gl"), ink]) { el.style.width = `${w * scale}px`; el.style.height = `${h * scale}px`; }
  if (ink.width !== w || ink.height !== h) { ink.width = w; ink.height = h; }
}
function buildFilmstrip() {
  const strip = $("filmstrip");
  const tile3d = document.createElement("div");
  tile3d.className = "tile view3d";
  tile3d.dataset.view = "3d";
  tile3d.textContent = "3D view";
  tile3d.onclick = () => selectView("3d");
  strip.append(tile3d);
  S.state.photos.forEach((p, k) => {
    const t = document.createElement("div");
    t.className = "tile";
    t.dataset.view = p.id;
    t.title = `scan frame ${p.index} (${p.name})`;
    t.innerHTML = `<img loading="lazy" src="api/photos/${k}/thumb.jpg" alt="frame ${p.index}"><span>${p.index}</span>`;
    t.onclick = () => selectView(p.id);
    strip.append(t);
  });
}

// ---- rendering -------------------------------------------------------------------------------------------------
function render() {
  if (!S.cam) return;
  const layers = [];
  const photo = S.viewId !== "3d";
  if (photo) layers.push({ mesh: "scan", depthOnly: true, depthPush: 0.002 });  // the room hides the avatar
  else {
    layers.push({ mesh: S.moving ? "scan_moving" : "scan", shade: 0 });
    if ($("show-proxies").checked) layers.push({ mesh: "proxies", shade: 1, blend: true });
  }
  if (S.anim) layers.push({ mesh: "body", shade: 2, tint: [0.93, 0.55, 0.2, 1] });
  renderer.draw(S.moving ? halfSize(S.cam) : S.cam, layers, photo ? [0, 0, 0, 0] : [0.96, 0.96, 0.95, 1]);
  drawInk();
}
// the same view at half the pixels (drawn while it moves: software WebGL fills pixels slowly)
function halfSize(cam) {
  const K = cam.intrinsics.map((row) => row.slice());
  for (const i of [0, 1]) { K[i][0] *= 0.5; K[i][1] *= 0.5; K[i][2] = (K[i][2] + 0.5) * 0.5 - 0.5; }
  return { ...cam, intrinsics: K, image_size: [Math.round(cam.image_size[0] / 2), Math.round(cam.image_size[1] / 2)] };
}
function colour(s) { return s.error ? "#b00020" : S.state.colours[s.motion] || "#333"; }
function sameCamera(a, b) { return JSON.stringify(a) === JSON.stringify(b); }
function polyline(points, style, width, dash) {
  if (points.length < 2) return;
  ctx.save();
  ctx.strokeStyle = style; ctx.lineWidth = width; ctx.lineJoin = ctx.lineCap = "round"; ctx.setLineDash(dash || []);
  ctx.beginPath();
  let pen = false;
  for (const p of points) {
    if (!p) { pen = false; continue; }
    if (pen) ctx.lineTo(p[0], p[1]); else ctx.moveTo(p[0], p[1]);
    pen = true;
  }
  ctx.stroke();
  ctx.restore();
}
function text(str, p, style) {
  const px = Math.max(14, S.cam.image_size[0] / 70);
  let y = p[1];
  // labels of strokes that end at the same place are stacked, not drawn over each other
  while (S.placed.some((q) => Math.abs(q[0] - p[0]) < px * 6 && Math.abs(q[1] - y) < px * 1.1)) y += px * 1.2;
  S.placed.push([p[0], y]);
  p = [p[0], y];
  ctx.save();
  ctx.font = `600 ${px}px system-ui, sans-serif`;
  ctx.lineWidth = px / 4; ctx.strokeStyle = "rgba(255,255,255,0.9)"; ctx.fillStyle = style;
  ctx.strokeText(str, p[0] + 6, p[1] - 6); ctx.fillText(str, p[0] + 6, p[1] - 6);
  ctx.restore();
}
function drawInk() {
  ctx.clearRect(0, 0, ink.width, ink.height);
  S.placed = [];
  const lw = Math.max(3, S.cam.image_size[0] / 300);
  if ($("show-labels").checked && S.viewId === "3d") {
    for (const o of S.state.labels) { const p = Cam.project(S.cam, o.anchor); if (p) text(o.name, p, "#333"); }
  }
  S.strokes.forEach((s, k) => {
    const here = s.view === S.viewId && (S.viewId !== "3d" || sameCamera(s.camera, S.cam));
    const name = s.error ? `${k + 1} ✕ ${shortReason(s.error)}` : `${k + 1} ${s.motion}${s.forced ? " (forced)" : ""}`;
    if ($("show-paths").checked && s.path) {
      polyline(s.path.map((p) => Cam.project(S.cam, p)), colour(s), lw * 0.8, [lw * 2, lw * 1.5]);
      if (!here) { const end = Cam.project(S.cam, s.path[s.path.length - 1]); if (end) text(name, end, colour(s)); }
    }
    if (here) {
      polyline(s.points, colour(s), lw, s.error ? [lw * 2, lw * 2] : []);
      text(name, s.points[s.points.length - 1], colour(s));
    }
  });
  if (S.drawing) polyline(S.drawing.points, "#111", lw);
}
function shortReason(error) { return error.replace(/^stroke \d+: /, "").split(/[;(]/)[0].trim(); }

// ---- the strokes list ------------------------------------------------------------------------------------------
const MOTIONS = ["auto", "walk", "run", "climb", "jump", "frontflip", "backflip"];
function setStrokes(strokes) { S.strokes = strokes; listStrokes(); drawInk(); }  // the 3D scene is unchanged
function listStrokes() {
  const list = $("stroke-list");
  list.innerHTML = "";
  S.strokes.forEach((s, k) => {
    const li = document.createElement("li");
    li.dataset.id = s.id;
    li.className = s.error ? "error" : "";
    const where = s.view === "3d" || s.view.startsWith("3d") ? "3D view" : `photo ${s.view.split(":")[1]}`;
    const what = s.error ? "no motion" : `${s.motion} ${s.forced ? "(forced)" : s.score.toFixed(2)}`;
    li.innerHTML = `<span class="chip" style="background:${colour(s)}"></span><span class="motion">${what}</span>
      <small> · ${where}</small><span class="tools"><button data-act="up" title="Earlier">↑</button><button data-act="down" title="Later">↓</button><button data-act="del" title="Delete">✕</button></span>
      <br><select title="Force a motion">${MOTIONS.map((m) => `<option ${m === (s.forced || "auto") ? "selected" : ""}>${m}</option>`).join("")}</select>`;
    if (s.error) { const r = document.createElement("span"); r.className = "reason"; r.textContent = s.error; li.append(r); }
    li.querySelector("select").onchange = (e) => run(() => api("POST", `api/strokes/${s.id}/motion`, { motion: e.target.value }));
    li.querySelector("select").onclick = (e) => e.stopPropagation();
    for (const b of li.querySelectorAll("button")) b.onclick = (e) => { e.stopPropagation(); strokeTool(b.dataset.act, k); };
    li.onclick = () => selectView(s.view.startsWith("3d") ? "3d" : s.view, s.view.startsWith("3d") ? s.camera : null);
    list.append(li);
  });
}
function strokeTool(act, k) {
  if (act === "del") return run(() => api("DELETE", `api/strokes/${S.strokes[k].id}`));
  const ids = S.strokes.map((s) => s.id), j = act === "up" ? k - 1 : k + 1;
  if (j < 0 || j >= ids.length) return;
  [ids[k], ids[j]] = [ids[j], ids[k]];
  run(() => api("POST", "api/order", { ids }));
}
async function run(call) {
  try { const data = await call(); if (data.strokes) setStrokes(data.strokes); return data; }
  catch (e) { say(e.message, true); return null; }
}

// ---- drawing and navigation ----------------------------------------------------------------------------------
function toImage(e) {
  const r = ink.getBoundingClientRect();
  return [(e.clientX - r.left) * ink.width / r.width, (e.clientY - r.top) * ink.height / r.height];
}
ink.addEventListener("contextmenu", (e) => e.preventDefault());
ink.addEventListener("pointerdown", (e) => {
  ink.setPointerCapture(e.pointerId);
  const navigate = S.viewId === "3d" && (e.button === 2 || $("navigate").checked);
  if (navigate) { S.nav = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 1 }; return; }
  if (e.button !== 0) return;
  const [u, v] = toImage(e);
  S.drawing = { t0: e.timeStamp, points: [[u, v, 0]] };
});
ink.addEventListener("pointermove", (e) => {
  if (S.nav) { orbit(e.clientX - S.nav.x, e.clientY - S.nav.y, S.nav.pan); S.nav.x = e.clientX; S.nav.y = e.clientY; return; }
  if (!S.drawing) return;
  const [u, v] = toImage(e);
  S.drawing.points.push([u, v, e.timeStamp - S.drawing.t0]);
  if (!S.inkQueued) { S.inkQueued = true; requestAnimationFrame(() => { S.inkQueued = false; drawInk(); }); }
});
ink.addEventListener("pointerup", async (e) => {
  if (S.nav) { S.nav = null; return; }
  const d = S.drawing;
  S.drawing = null;
  if (!d) return;
  const [u, v] = toImage(e);
  const last = d.points[d.points.length - 1];
  if (last[0] !== u || last[1] !== v) d.points.push([u, v, e.timeStamp - d.t0]);
  const points = d.points.map((p) => [round(p[0], 2), round(p[1], 2), round(p[2], 1)]);
  if (points.length < 2) { drawInk(); return; }
  const released = performance.now();
  if ($("template-mode").checked) {
    const motion = $("template-motion").value;
    const data = await run(() => api("POST", "api/templates", { motion, points }));
    if (data) say(`template ${data.name} saved: ${data.template}`);
    drawInk();
    return;
  }
  const body = { points, view: S.viewId };
  if (S.viewId === "3d") body.camera = { intrinsics: S.cam3d.intrinsics, camera_to_world: S.cam3d.camera_to_world, image_size: S.cam3d.image_size };
  const data = await run(() => api("POST", "api/strokes", body));
  if (data) {
    const ms = performance.now() - released;
    S.stats.labelMs.push(ms);
    const s = data.stroke;
    say(s.error ? s.error : `stroke ${S.strokes.length}: ${s.motion} (score ${s.score.toFixed(2)}) in ${ms.toFixed(0)} ms`, !!s.error);
  }
});
function round(x, n) { const f = 10 ** n; return Math.round(x * f) / f; }
ink.addEventListener("wheel", (e) => { if (S.viewId !== "3d") return; e.preventDefault(); zoom(Math.exp(e.deltaY * 0.001)); }, { passive: false });

function orbitState() {
  if (S.orbit) return S.orbit;
  const C = S.cam3d.camera_to_world, eye = [C[0][3], C[1][3], C[2][3]], f = [C[0][2], C[1][2], C[2][2]];
  const t = f[1] < -0.05 ? (0.2 - eye[1]) / f[1] : 3;
  const target = [eye[0] + f[0] * t, eye[1] + f[1] * t, eye[2] + f[2] * t];
  const d = [eye[0] - target[0], eye[1] - target[1], eye[2] - target[2]], dist = Math.hypot(...d);
  S.orbit = { target, dist, yaw: Math.atan2(d[0], d[2]), pitch: Math.asin(d[1] / dist) };
  return S.orbit;
}
function moving() {  // a coarser scan while the view moves; the full one once it rests
  S.moving = true;
  clearTimeout(S.restTimer);
  S.restTimer = setTimeout(() => { S.moving = false; render(); }, 200);
}
function placeOrbit() {
  moving();
  const o = S.orbit, cp = Math.cos(o.pitch);
  const eye = [o.target[0] + o.dist * cp * Math.sin(o.yaw), o.target[1] + o.dist * Math.sin(o.pitch), o.target[2] + o.dist * cp * Math.cos(o.yaw)];
  S.cam3d = { ...S.cam3d, camera_to_world: Cam.lookAt(eye, o.target) };
  S.cam = S.cam3d;
  render();
}
function orbit(dx, dy, pan) {
  const o = orbitState();
  if (pan) {
    const C = S.cam3d.camera_to_world, k = o.dist * 0.0015;
    for (let i = 0; i < 3; i++) o.target[i] -= (C[i][0] * dx + C[i][1] * dy) * k;
  } else {
    o.yaw -= dx * 0.006;
    o.pitch = Math.max(-1.45, Math.min(1.45, o.pitch + dy * 0.006));
  }
  placeOrbit();
}
function zoom(factor) { const o = orbitState(); o.dist = Math.max(0.3, Math.min(40, o.dist * factor)); placeOrbit(); }

// ---- animate and play -----------------------------------------------------------------------------------------
async function animate() {
  const started = performance.now();
  say("animating ...");
  const anim = await run(() => api("POST", "api/animate"));
  if (!anim) return;
  S.anim = anim;
  S.bodyPositions = new Float32Array(S.body.points.length);
  $("scrub").max = anim.frames - 1;
  $("scrub").disabled = $("play").disabled = false;
  S.firstFrameAt = null;
  S.animateStarted = started;
  play(true);
  say(`${anim.frames} frames (${(anim.frames / 30).toFixed(1)} s at 30 fps): ${anim.motions.join(", ")}; composed in ${anim.seconds} s`);
}
function showFrame(f) {
  S.frame = f;
  skin(S.body, S.anim.poses, f, S.anim.joints, S.bodyPositions);
  renderer.updatePositions("body", S.bodyPositions);
  render();
  const k = S.anim.ranges.findIndex(([a, b]) => f >= a && f <= b);
  $("frame").textContent = `frame ${f} / ${S.anim.frames - 1} · 30 fps${k >= 0 ? ` · ${S.anim.motions[k]} (stroke ${k + 1})` : ""}`;
  $("scrub").value = f;
  if (S.firstFrameAt === null) { S.firstFrameAt = performance.now(); S.stats.animateMs = S.firstFrameAt - S.animateStarted; }
}
function play(on) {
  S.playing = on;
  $("play").textContent = on ? "Pause" : "Play";
  if (on) { S.playStart = performance.now() - S.frame / 30 * 1000; requestAnimationFrame(tick); }
}
function tick(now) {
  if (!S.playing || !S.anim) return;
  const f = Math.floor((now - S.playStart) / 1000 * 30) % S.anim.frames;
  if (f !== S.frame || S.firstFrameAt === null) showFrame(f);
  requestAnimationFrame(tick);
}

// ---- buttons ------------------------------------------------------------------------------------------------------
$("undo").onclick = () => run(() => api("POST", "api/undo"));
$("clear").onclick = () => run(() => api("POST", "api/clear"));
$("animate").onclick = animate;
$("save").onclick = async () => {
  const data = await run(() => api("POST", "api/save", { name: $("shot-name").value }));
  if (data) say(`saved ${data.strokes_file}\nand the shot ${data.shot}`);
  S.stats.saved = data;
};
$("play").onclick = () => play(!S.playing);
$("scrub").oninput = (e) => { play(false); showFrame(Number(e.target.value)); };
for (const id of ["show-proxies", "show-labels", "show-paths"]) $(id).onchange = render;
document.addEventListener("keydown", (e) => { if ((e.ctrlKey || e.metaKey) && e.key === "z") { e.preventDefault(); $("undo").click(); } });
window.addEventListener("resize", () => { layout(); render(); });
// measured by bench/bench_draw.py: milliseconds per rendered 3D view while orbiting
window.usdanimOrbitBench = (n) => {
  selectView("3d");
  const gl = renderer.gl, px = new Uint8Array(4), t = performance.now();
  for (let i = 0; i < n; i++) { orbit(4, 0, false); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px); }
  return (performance.now() - t) / n;
};

async function start() {
  try {
    S.state = await api("GET", "api/state");
    S.body = await api("GET", "api/body");
    const names = ["scan", "scan_moving", "proxies"];
    const blobs = await Promise.all(names.map((m) => fetch(`api/${m}.bin`).then((r) => r.arrayBuffer())));
    names.forEach((m, i) => renderer.addBlob(m, blobs[i]));
    const nv = S.body.points.length / 3;
    renderer.addMesh("body", new Float32Array(S.body.points), new Uint8Array(nv * 4).fill(255), new Uint32Array(S.body.faces), true);
    $("shot-name").value = S.state.shot;
    $("notes").textContent = S.state.notes.join("\n");
    const o = S.state.opening;
    S.cam3d = { intrinsics: o.intrinsics, camera_to_world: o.camera_to_world, image_size: o.image_size };
    buildFilmstrip();
    selectView(S.state.photos.length ? S.state.photos[0].id : "3d");
    setStrokes(S.state.strokes);
    say(S.state.photos.length ? "Pick a photo or the 3D view, and draw." : "Draw on the 3D view.");
    S.stats.ready = true;
  } catch (e) { say(`could not start: ${e.message}`, true); }
}
start();
