// SPDX-License-Identifier: MIT
// screenlit's viewer page. The server (`screenlit view`) relights every view at this window's
// pixels and sends raw RGBA; this page only keeps the view's state (light, mode, parameters,
// position and zoom), asks for a repaint when it changes (one request in flight, the latest
// state wins) and draws what comes back. The state lives in the URL's fragment, so a link
// reproduces the view.
"use strict";

const $ = (id) => document.getElementById(id);
const TOKEN = new URLSearchParams(location.search).get("token") || "";
const state = { light: null, mode: "relit", params: {}, cx: 0, cy: 0, zoom: 0 };  // zoom: screen px per image px
// Compare: the other side's light, mode and parameters (B's while A is edited, A's while B is);
// both sides share the position and zoom, so pan and zoom are synchronised.
const other = { light: null, mode: "relit", params: {} };
const compare = { kind: "off", split: 0.5, editingB: false };
const sideA = () => (compare.editingB ? other : state), sideB = () => (compare.editingB ? state : other);
let info = null;
// What the tests and the bench read: renders done, the last one's times and level.
// firstViewMs: the first picture (perhaps the preview); firstExactMs: the first from the model.
// coarse: the last view was a half-resolution one (a drag in progress).
window.screenlit = { renders: 0, lastMs: 0, lastServerMs: 0, lastLevel: -1, provisional: false, firstViewMs: -1, firstExactMs: -1, error: "", coarse: false };

function say(text, error) {
  const m = $("message");
  m.textContent = text || "";
  m.className = "message" + (error ? " error" : "");
  window.screenlit.error = error ? text : "";
}

// v to d decimals, trailing zeros after the point dropped ("0.5", "100", never "1" for 100).
const fmt = (v, d = 4) => { const t = Number(v).toFixed(d); return t.includes(".") ? t.replace(/\.?0+$/, "") : t; };

function modeInfo(name) { return info.modes.find((m) => m.name === name); }

// The query of a view: the server's /api/render and /api/snapshot.png take the same one.
function viewQuery(W, H, k = 1, side = state) {
  const scale = 1 / state.zoom;
  const w = Math.ceil(W / k), h = Math.ceil(H / k);
  // The window's origin on whole window pixels (at 1:1, on whole image pixels: crisp, and the
  // pixels relight gives).
  const snap = (v) => Math.round(v / scale) * scale;
  const q = new URLSearchParams({
    token: TOKEN, w, h, scale: String(scale * k),
    x0: String(snap(state.cx - (W / 2) * scale)), y0: String(snap(state.cy - (H / 2) * scale)),
    light: side.light.map((v) => fmt(v, 6)).join(","), mode: side.mode,
  });
  for (const p of modeInfo(side.mode).params) q.set(p.name, String(paramValue(p, side)));
  return q;
}

function paramValue(p, side = state) { return side.params[p.name] !== undefined ? side.params[p.name] : p.value; }

function writeHash() {
  const A = compare.kind === "off" ? state : sideA(), B = sideB();
  const h = new URLSearchParams({
    light: A.light.map((v) => fmt(v, 5)).join(","), mode: A.mode,
    cx: fmt(state.cx, 2), cy: fmt(state.cy, 2), zoom: fmt(state.zoom, 5),
  });
  for (const p of modeInfo(A.mode).params) h.set(p.name, String(paramValue(p, A)));
  if (compare.kind !== "off") {  // B's light, mode and parameters prefixed "b."
    h.set("compare", compare.kind); h.set("split", fmt(compare.split, 3));
    if (compare.editingB) h.set("edit", "b");
    h.set("b.light", B.light.map((v) => fmt(v, 5)).join(",")); h.set("b.mode", B.mode);
    for (const p of modeInfo(B.mode).params) h.set("b." + p.name, String(paramValue(p, B)));
  }
  history.replaceState(null, "", location.pathname + location.search + "#" + h.toString());
}

function readHash() {
  const h = new URLSearchParams(location.hash.slice(1));
  if (h.get("light")) {
    const l = h.get("light").split(",").map(Number);
    if (l.length === 3 && l.every(Number.isFinite) && Math.hypot(...l) > 1e-9) setLight(l, false);
  }
  if (h.get("mode") && modeInfo(h.get("mode"))) state.mode = h.get("mode");
  for (const p of modeInfo(state.mode).params)
    if (h.get(p.name) !== null && Number.isFinite(Number(h.get(p.name)))) state.params[p.name] = Number(h.get(p.name));
  for (const k of ["cx", "cy", "zoom"])
    if (h.get(k) !== null && Number.isFinite(Number(h.get(k)))) state[k] = Number(h.get(k));
  if (["split", "side"].includes(h.get("compare"))) {
    compare.kind = h.get("compare");
    const sp = Number(h.get("split"));
    if (Number.isFinite(sp)) compare.split = Math.min(1, Math.max(0, sp));
    const l = (h.get("b.light") || "").split(",").map(Number);
    if (l.length === 3 && l.every(Number.isFinite) && Math.hypot(...l) > 1e-9) other.light = l.map((v) => v / Math.hypot(...l));
    if (h.get("b.mode") && modeInfo(h.get("b.mode"))) other.mode = h.get("b.mode");
    for (const p of modeInfo(other.mode).params)
      if (h.get("b." + p.name) !== null && Number.isFinite(Number(h.get("b." + p.name)))) other.params[p.name] = Number(h.get("b." + p.name));
    if (!other.light) other.light = state.light.slice();
    compare.editingB = false;
    if (h.get("edit") === "b") { swapSides(); compare.editingB = true; }  // state: the side the controls edit
  }
}

// ---- the light ------------------------------------------------------------------------------
function setLight(l, repaint = true) {
  const n = Math.hypot(...l);
  state.light = l.map((v) => v / n);
  const [x, y, z] = state.light;
  const elev = 90 - Math.acos(Math.max(-1, Math.min(1, z))) * 180 / Math.PI;
  let az = Math.atan2(y, x) * 180 / Math.PI;
  if (az < 0) az += 360;
  $("elevation").value = elev; $("azimuth").value = az;
  $("elevation-value").textContent = fmt(elev, 1) + "°";
  $("azimuth-value").textContent = fmt(az, 1) + "°";
  $("light-readout").textContent = "x " + fmt(x, 4) + "  y " + fmt(y, 4) + "  z " + fmt(z, 4) +
    "\nazimuth " + fmt(az, 1) + "°  elevation " + fmt(elev, 1) + "°";
  drawHemisphere();
  if (repaint) changed();
}

function lightFromDisc(x, y) {
  const r = Math.hypot(x, y);
  if (r > 1) { x /= r; y /= r; }
  return [x, y, Math.sqrt(Math.max(0, 1 - x * x - y * y))];
}

function lightFromAngles() {
  const e = Number($("elevation").value) * Math.PI / 180, a = Number($("azimuth").value) * Math.PI / 180;
  setLight([Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)]);
}

function drawHemisphere() {
  const c = $("hemisphere"), g = c.getContext("2d"), R = c.width / 2;
  const [x, y] = state.light;
  g.clearRect(0, 0, c.width, c.height);
  const grad = g.createRadialGradient(R + x * R * 0.6, R - y * R * 0.6, 5, R, R, R);
  grad.addColorStop(0, "#fff"); grad.addColorStop(1, "#223");
  g.fillStyle = grad;
  g.beginPath(); g.arc(R, R, R - 1, 0, 2 * Math.PI); g.fill();
  g.strokeStyle = "#555";
  for (const zen of [30, 60, 80]) { g.beginPath(); g.arc(R, R, (R - 1) * Math.sin(zen * Math.PI / 180), 0, 2 * Math.PI); g.stroke(); }
  if (info) {  // the sampled cone: beyond it the model blends towards Lambert
    g.strokeStyle = "#4a8"; g.setLineDash([4, 4]);
    g.beginPath(); g.arc(R, R, (R - 1) * Math.sin(Math.min(89, info.sampled_cone_deg) * Math.PI / 180), 0, 2 * Math.PI); g.stroke();
    g.setLineDash([]);
  }
  g.fillStyle = "#fc3";
  g.beginPath(); g.arc(R + x * (R - 1), R - y * (R - 1), 7, 0, 2 * Math.PI); g.fill();
}

// ---- rendering ------------------------------------------------------------------------------
let inFlight = false, dirty = false, changedAt = 0;
const canvas = $("view");

function canvasSize() {
  const b = canvas.getBoundingClientRect();
  return [Math.max(1, Math.round(b.width)), Math.max(1, Math.round(b.height))];
}

function changed() {
  changedAt = performance.now();
  if (compare.kind !== "off") compareReadout();
  writeHash();
  updateCommand();
  dirty = true;
  if (!inFlight) render();
}

// While a pointer drags (the light, the image, a slider) views are asked at half the window's
// resolution, a quarter of the pixels to relight and send, and drawn scaled; the full one
// follows when the pointer is let go.
let interacting = false;
let modelIn = false;  // the server has read the whole model (info.loaded)
const coarseCanvas = document.createElement("canvas");

// A published site (static.js, `screenlit publish`) relights here; else the server does.
const STATIC = window.ScreenlitStatic || null;
// Tiles arriving: one repaint for those that arrived together (a repaint takes a few hundred ms
// in JavaScript; one per tile would keep the page busy until the last).
let tilesLoading = !!STATIC, tileTimer = 0;  // the first view comes before its tiles
if (STATIC) STATIC.onTile = () => {
  if (!tileTimer) tileTimer = setTimeout(() => { tileTimer = 0; dirty = true; if (!inFlight) render(); }, 150);
};

// A view: {status, text (the error), bytes (RGBA), level, provisional, ms (the relight's)}.
async function fetchView(query) {
  if (STATIC) return STATIC.render(new URLSearchParams(query));
  const r = await fetch("/api/render?" + query, { cache: "no-store" });
  if (!r.ok) {
    let text = "HTTP " + r.status;
    try { text = (await r.json()).error || text; } catch (e) { /* not JSON */ }
    return { status: r.status, text };
  }
  return {
    status: 200, bytes: new Uint8ClampedArray(await r.arrayBuffer()), ms: Number(r.headers.get("X-Screenlit-Ms")),
    level: Number(r.headers.get("X-Screenlit-Level")), provisional: r.headers.get("X-Screenlit-Provisional") === "1",
  };
}

// While the model loads: ask the server (cheaply) until it is in, then repaint once.
let waiting = false;
async function waitForModel() {
  if (waiting) return;
  waiting = true;
  try {
    for (;;) {
      await new Promise((ok) => setTimeout(ok, 300));
      const r = await fetch("/api/info?token=" + encodeURIComponent(TOKEN), { cache: "no-store" });
      const i = await r.json();
      if (i.loaded || i.error) { modelIn = true; break; }
    }
  } catch (e) { /* the next render says what is wrong */ }
  waiting = false;
  dirty = true;
  if (!inFlight) render();
}

// The window's panels: the whole window (compare off, or the split slider's two sides over
// it), or two halves side by side, each showing the image about the same centre.
function panels(W) {
  if (compare.kind !== "side") return [{ x: 0, w: W }];
  const w2 = Math.floor(W / 2);
  return [{ x: 0, w: w2 }, { x: W - w2, w: w2 }];
}

// What each repaint asks for: one view, or A's and B's (the split slider: both over the whole
// window, B drawn right of the split; side by side: one per half).
function renderJobs(W) {
  if (compare.kind === "off") return [{ side: state, x: 0, w: W, from: 0 }];
  if (compare.kind === "split") return [{ side: sideA(), x: 0, w: W, from: 0 }, { side: sideB(), x: 0, w: W, from: Math.round(compare.split * W) }];
  const [pa, pb] = panels(W);
  return [{ side: sideA(), x: pa.x, w: pa.w, from: 0 }, { side: sideB(), x: pb.x, w: pb.w, from: 0 }];
}

// One repaint's pictures: jobs [{r (the view), x, w, from}] in canvas pixels (from: the first
// column drawn) and the views' queries. A comparison on the server is one request: both sides
// relit from one gathered model (the same window and position) and composed there, one
// transfer; a published page relights each side itself.
async function fetchFrame(W, H, k) {
  const jobs = renderJobs(W);
  for (const j of jobs) j.query = viewQuery(j.w, H, k, j.side).toString();
  const queries = jobs.map((j) => j.query);
  if (jobs.length === 1 || STATIC) {
    let ms = 0;
    for (const j of jobs) {
      j.r = await fetchView(j.query);
      if (j.r.status !== 200) return { failed: j.r, jobs, queries };
      ms += j.r.ms;
    }
    return { jobs, queries, ms };
  }
  const q = new URLSearchParams(jobs[0].query);
  for (const [key, v] of new URLSearchParams(jobs[1].query))
    if (!["token", "w", "h", "scale", "x0", "y0", "intensity"].includes(key)) q.set("b." + key, v);
  q.set("compare", compare.kind);
  if (compare.kind === "split") q.set("at", String(Math.min(Math.ceil(W / k), Math.round(jobs[1].from / k))));
  const r = await fetchView(q.toString());
  if (r.status !== 200) return { failed: r, jobs, queries };
  if (compare.kind === "split") return { jobs: [Object.assign(jobs[0], { r, from: 0 })], queries, ms: r.ms };
  const n = Math.ceil(jobs[0].w / k) * Math.ceil(H / k) * 4;
  jobs[0].r = Object.assign({}, r, { bytes: r.bytes.slice(0, n) });
  jobs[1].r = Object.assign({}, r, { bytes: r.bytes.slice(n) });
  return { jobs, queries, ms: r.ms };
}

async function render() {
  if (!info) return;
  dirty = false;
  inFlight = true;
  const started = changedAt;
  const [W, H] = canvasSize();
  // Half resolution while a pointer drags, and while the model loads (the overview it is relit
  // from has fewer pixels than the window) or a published page's tiles do: a quarter of the
  // pixels to relight and send.
  const k = interacting || !modelIn || tilesLoading ? 2 : 1;
  const drawn = { cx: state.cx, cy: state.cy, zoom: state.zoom, W, H };
  try {
    const tFetch = performance.now();
    const frame = await fetchFrame(W, H, k);
    const jobs = frame.jobs, queries = frame.queries;
    let failed = frame.failed || null;
    for (const j of failed ? [] : jobs) {
      j.pw = Math.ceil(j.w / k); j.ph = Math.ceil(H / k);
      if (j.r.bytes.length !== j.pw * j.ph * 4) { failed = { status: 0 }; break; }
    }
    const tHeaders = performance.now();
    if (failed && failed.status === 503) {  // the model is still being read: say so, ask again
      say(failed.text, false);
      setTimeout(() => { dirty = true; if (!inFlight) render(); }, 250);
    } else if (failed && failed.status) {
      say(failed.text, true);
    } else if (!failed) {
      const r = jobs[0].r;
      const tBody = performance.now();
      if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
      const g = canvas.getContext("2d");
      if (k > 1 || jobs.length > 1) g.clearRect(0, 0, W, H);
      for (const j of jobs) {
        const img = new ImageData(j.r.bytes, j.pw, j.ph);
        if (k === 1) {
          g.putImageData(img, j.x, 0, j.from, 0, j.pw - j.from, j.ph);
        } else {
          coarseCanvas.width = j.pw; coarseCanvas.height = j.ph;
          coarseCanvas.getContext("2d").putImageData(img, 0, 0);
          g.save();
          g.beginPath(); g.rect(j.x + j.from, 0, j.w - j.from, H); g.clip();
          g.imageSmoothingEnabled = true;
          g.drawImage(coarseCanvas, j.x, 0, j.pw * k, j.ph * k);
          g.restore();
        }
      }
      lastDrawn = drawn;
      drawOverlay();
      const s = window.screenlit;
      s.phases = [tHeaders - tFetch, tBody - tHeaders, performance.now() - tBody];
      s.renders++;
      s.lastQuery = queries[0];
      s.lastQueries = queries;
      s.coarse = k > 1;
      s.lastMs = performance.now() - started;
      s.lastServerMs = frame.ms;
      s.lastLevel = r.level;
      s.provisional = jobs.some((j) => j.r.provisional);
      $("snapshot").classList.toggle("waiting", s.provisional);  // the server refuses it (503) meanwhile
      if (s.firstViewMs < 0) s.firstViewMs = performance.now();
      tilesLoading = !!STATIC && s.provisional;
      if (STATIC && !s.provisional && k > 1 && !interacting) dirty = true;  // all in: the full view
      if (s.provisional && STATIC) {
        say("loading tiles…", false);  // STATIC.onTile repaints as they arrive
      } else if (s.provisional) {
        // Relit from the file's overview while the model loads: the same view again, sharper,
        // once it is in.
        say("reading the model… (the overview meanwhile)", false);
        waitForModel();
      } else {
        if (!modelIn) {  // in without an overview first (a small file): now at full resolution
          modelIn = true;
          if (k > 1 && !interacting) dirty = true;
        }
        if (s.firstExactMs < 0 && k === 1) s.firstExactMs = performance.now();
        say("");
      }
      $("status").textContent = Math.ceil(W / k) + "×" + Math.ceil(H / k) + " at " + fmt(state.zoom * 100, 1) + " %, level " + s.lastLevel +
        (s.provisional ? " (overview)" : "") + ", relit in " + fmt(s.lastServerMs, 0) + " ms";
    }
  } catch (e) {
    say("the server does not answer (" + e.message + "): is screenlit view still running?", true);
  }
  inFlight = false;
  if (dirty) render();
}

function fitView() {
  const [W, h] = canvasSize(), w = panels(W)[0].w;  // side by side: the image fitted to a half
  state.zoom = Math.min(w / info.width, h / info.height);
  state.cx = info.width / 2; state.cy = info.height / 2;
  changed();
}

// ---- the mode menu --------------------------------------------------------------------------
function buildParams() {
  const box = $("params");
  box.textContent = "";
  for (const p of modeInfo(state.mode).params) {
    const label = document.createElement("label");
    const input = document.createElement("input");
    const span = document.createElement("span");
    const integer = p.name === "samples" || p.name === "tile";
    input.type = "range"; input.min = p.lo; input.max = p.hi;
    input.step = integer ? 1 : Math.pow(10, Math.floor(Math.log10((p.hi - p.lo) / 100)));
    input.value = paramValue(p);
    input.id = "param-" + p.name;
    span.textContent = " " + fmt(paramValue(p), 3);
    input.addEventListener("input", () => {
      let v = Number(input.value);
      if (p.name === "samples") v = v < 17 ? 9 : v < 37 ? 25 : 49;
      if (p.name === "tile") v = v < 12 ? 8 : v < 24 ? 16 : 32;
      state.params[p.name] = v;
      span.textContent = " " + fmt(v, 3);
      changed();
    });
    label.append(p.name + " ", input, span);
    box.append(label);
  }
}

function updateCommand() {
  if (!info) return;
  const l = state.light.map((v) => fmt(v, 4)).join(",");
  const ps = modeInfo(state.mode).params;
  const opts = ps.map((p) => " --" + p.name + " " + paramValue(p)).join("");
  const rest = ps.map((p) => "&" + p.name + "=" + paramValue(p)).join("");
  const q = (s) => "'" + s.replace(/'/g, "'\\''") + "'";
  const out = info.name.replace(/\.[^.]*$/, "") + "_" + state.mode + ".png";
  $("command").textContent = "screenlit relight " + q(info.path) + " --light " + l + " --mode " + state.mode + opts +
    " -o " + out + "\n\noiiotool " + q(info.path + "?light=" + l + "&mode=" + state.mode + rest) + " -o " + out;
  const [w, h] = canvasSize();
  $("snapshot").href = "/api/snapshot.png?" + viewQuery(w, h).toString();
}

// ---- pointer: pan, zoom, pinch, light ----------------------------------------------------------
const pointers = new Map();
let pinchStart = null;

// The image point under (px, py) stays there (side by side: under the pointer in its half).
function zoomAbout(px, py, factor) {
  const [w, h] = canvasSize();
  const pan = panels(w).find((q) => px >= q.x && px < q.x + q.w) || { x: 0, w };
  const dx = px - pan.x - pan.w / 2;
  const ix = state.cx + dx / state.zoom, iy = state.cy + (py - h / 2) / state.zoom;
  state.zoom = Math.max(1 / 4096, Math.min(64, state.zoom * factor));
  state.cx = ix - dx / state.zoom; state.cy = iy - (py - h / 2) / state.zoom;
  changed();
}

function lightFromCanvas(ev) {
  const b = canvas.getBoundingClientRect(), R = Math.min(b.width, b.height) / 2;
  setLight(lightFromDisc((ev.clientX - b.left - b.width / 2) / R, -(ev.clientY - b.top - b.height / 2) / R));
}

canvas.addEventListener("pointerdown", (ev) => {
  canvas.setPointerCapture(ev.pointerId);
  // With a drawing tool, a click (moved < 4 px) is a vertex; a drag still pans.
  pointers.set(ev.pointerId, { x: ev.clientX, y: ev.clientY, light: ev.shiftKey || ev.altKey,
    click: tool !== "pan" && !(ev.shiftKey || ev.altKey), sx: ev.clientX, sy: ev.clientY });
  if (pointers.size === 2) {
    const [a, b] = [...pointers.values()];
    pinchStart = { d: Math.hypot(a.x - b.x, a.y - b.y), zoom: state.zoom };
  } else if (ev.shiftKey || ev.altKey) {
    lightFromCanvas(ev);
  }
});
canvas.addEventListener("pointermove", (ev) => {
  const p = pointers.get(ev.pointerId);
  if (!p) return;
  if (pointers.size === 2 && pinchStart) {
    p.x = ev.clientX; p.y = ev.clientY;
    const [a, b] = [...pointers.values()];
    const d = Math.hypot(a.x - b.x, a.y - b.y), r = canvas.getBoundingClientRect();
    zoomAbout((a.x + b.x) / 2 - r.left, (a.y + b.y) / 2 - r.top, pinchStart.zoom * d / pinchStart.d / state.zoom);
    return;
  }
  if (p.light) { lightFromCanvas(ev); return; }
  if (p.click) {
    if (Math.hypot(ev.clientX - p.sx, ev.clientY - p.sy) < 4) { hoverDraft(ev); return; }
    p.click = false;  // a drag: pan
  }
  state.cx -= (ev.clientX - p.x) / state.zoom; state.cy -= (ev.clientY - p.y) / state.zoom;
  p.x = ev.clientX; p.y = ev.clientY;
  changed();
});
const release = (ev) => {
  const p = pointers.get(ev.pointerId);
  if (p && p.click && ev.type === "pointerup" && pointers.size === 1) addVertex(ev);
  pointers.delete(ev.pointerId);
  if (pointers.size < 2) pinchStart = null;
};
// Any drag: coarse views until the pointer is let go, then the full one.
document.addEventListener("pointerdown", (ev) => {
  if (ev.target === canvas || ev.target.id === "hemisphere" || ev.target.type === "range") interacting = true;
}, true);
document.addEventListener("pointerup", () => { if (interacting) { interacting = false; changed(); } }, true);
canvas.addEventListener("pointerup", release);
canvas.addEventListener("pointercancel", release);
canvas.addEventListener("wheel", (ev) => {
  ev.preventDefault();
  const r = canvas.getBoundingClientRect();
  zoomAbout(ev.clientX - r.left, ev.clientY - r.top, Math.exp(-ev.deltaY * 0.0015));
}, { passive: false });

{
  const c = $("hemisphere");
  let dragging = false;
  const move = (ev) => {
    const b = c.getBoundingClientRect(), R = b.width / 2;
    setLight(lightFromDisc((ev.clientX - b.left - R) / R, -(ev.clientY - b.top - R) / R));
  };
  c.addEventListener("pointerdown", (e) => { dragging = true; c.setPointerCapture(e.pointerId); move(e); });
  c.addEventListener("pointermove", (e) => { if (dragging) move(e); });
  c.addEventListener("pointerup", () => { dragging = false; });
}
$("elevation").addEventListener("input", lightFromAngles);
$("azimuth").addEventListener("input", lightFromAngles);
$("mode").addEventListener("change", () => { state.mode = $("mode").value; buildParams(); changed(); });
$("fit").addEventListener("click", fitView);
$("one").addEventListener("click", () => { const [w, h] = canvasSize(); zoomAbout(w / 2, h / 2, 1 / state.zoom); });
$("fullscreen").addEventListener("click", () => {
  if (document.fullscreenElement) document.exitFullscreen(); else document.documentElement.requestFullscreen();
});
// The published page's snapshot: the view relit here, as a PNG with the same text chunks as the
// server's (screenlit:light, mode, modeParams, source).
function crc32(bytes) {
  let c = -1;
  for (let i = 0; i < bytes.length; ++i) {
    c ^= bytes[i];
    for (let k = 0; k < 8; ++k) c = (c >>> 1) ^ (0xEDB88320 & -(c & 1));
  }
  return (c ^ -1) >>> 0;
}
// tEXt chunks (Latin-1 text) for `pairs`, iTXt (UTF-8) for `intl`.
function withText(png, pairs, intl = []) {
  const enc = new TextEncoder(), chunks = [];
  const all = pairs.map(([k, v]) => ["tEXt" + k + "\0" + v]).concat(intl.map(([k, v]) => ["iTXt" + k + "\0\0\0\0\0" + v]));
  for (const [text] of all) {
    const body = enc.encode(text);
    const c = new Uint8Array(body.length + 8);
    new DataView(c.buffer).setUint32(0, body.length - 4);
    c.set(body, 4);
    new DataView(c.buffer).setUint32(body.length + 4, crc32(body));
    chunks.push(c);
  }
  const at = 33;  // after the signature and IHDR
  const out = new Uint8Array(png.length + chunks.reduce((n, c) => n + c.length, 0));
  out.set(png.subarray(0, at), 0);
  let o = at;
  for (const c of chunks) { out.set(c, o); o += c.length; }
  out.set(png.subarray(at), o);
  return out;
}
// With annotations, measures, a scale bar or a comparison on the view, the snapshot is the
// canvas as shown with its overlay (both pages); the annotations and measures go in its metadata.
const overlaid = () => (notesShown && (notes.length > 0 || !!draft || pixelMm() > 0)) || compare.kind !== "off";
async function overlaidSnapshot() {
  const s = window.screenlit;
  if (s.coarse || s.provisional) { say("the snapshot waits for the full view: try again in a moment", false); return; }
  const c = document.createElement("canvas");
  c.width = canvas.width; c.height = canvas.height;
  const g = c.getContext("2d");
  g.drawImage(canvas, 0, 0);
  drawOverlay(g);
  const blob = await new Promise((ok) => c.toBlob(ok, "image/png"));
  const A = compare.kind === "off" ? state : sideA(), B = sideB();
  const params = (side) => modeInfo(side.mode).params.map((p) => p.name + "=" + paramValue(p, side)).join("&");
  const pairs = [["Software", STATIC ? "screenlit publish" : "screenlit view"], ["screenlit:source", info.path],
    ["screenlit:light", A.light.map((v) => v.toFixed(6)).join(",")], ["screenlit:mode", A.mode], ["screenlit:modeParams", params(A)]];
  if (compare.kind !== "off")
    pairs.push(["screenlit:compare", compare.kind + (compare.kind === "split" ? " at " + fmt(compare.split, 3) : "") +
      "; B: light " + B.light.map((v) => v.toFixed(6)).join(",") + ", mode " + B.mode + (params(B) ? ", " + params(B) : "")]);
  const intl = [];
  if (notesShown && notes.length) {
    intl.push(["screenlit:annotations", JSON.stringify(toW3C())]);
    const ms = notes.filter((n) => MEASURES[n.kind]).map((n) => (n.text ? n.text + ": " : "") + measureOf(n.kind, n.pts).text);
    if (ms.length) intl.push(["screenlit:measures", ms.join("\n")]);
  }
  if (pixelMm()) pairs.push(["screenlit:pixelSizeMm", String(pixelMm())]);
  const png = withText(new Uint8Array(await blob.arrayBuffer()), pairs, intl);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(new Blob([png], { type: "image/png" }));
  a.download = info.name.replace(/\.[^.]*$/, "") + "_" + A.mode + (compare.kind !== "off" ? "_vs_" + B.mode : "") + ".png";
  a.click();
  s.snapshotPng = png;  // what the tests read
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}
$("snapshot").addEventListener("click", async (e) => {
  if (overlaid()) { e.preventDefault(); await overlaidSnapshot(); return; }
  if (!STATIC) return;  // the server's /api/snapshot.png
  e.preventDefault();
  const [w, h] = canvasSize();
  const q = viewQuery(w, h);
  const r = await STATIC.render(q);
  const c = document.createElement("canvas");
  c.width = w; c.height = h;
  c.getContext("2d").putImageData(new ImageData(r.bytes, w, h), 0, 0);
  const blob = await new Promise((ok) => c.toBlob(ok, "image/png"));
  const params = modeInfo(state.mode).params.map((p) => p.name + "=" + paramValue(p)).join("&");
  const png = withText(new Uint8Array(await blob.arrayBuffer()), [["Software", "screenlit publish"],
    ["screenlit:source", info.path], ["screenlit:light", state.light.map((v) => v.toFixed(6)).join(",")],
    ["screenlit:mode", state.mode], ["screenlit:modeParams", params]]);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(new Blob([png], { type: "image/png" }));
  a.download = info.name.replace(/\.[^.]*$/, "") + "_" + state.mode + ".png";
  a.click();
  window.screenlit.snapshotPng = png;  // what the tests read
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
});
$("copy").addEventListener("click", async () => {
  try { await navigator.clipboard.writeText($("command").textContent); $("status").textContent = "copied"; }
  catch (e) { $("status").textContent = "copy failed (" + e.message + "): select the text below"; }
});
window.addEventListener("resize", () => changed());

// ---- measure and annotate ------------------------------------------------------------------
// Annotations and measures live in image pixels (x right, y down, pixel centres at +0.5) and are
// kept as a W3C Web Annotation page (docs/viewer.md): beside the file through the server, or, on
// a published page, the site's annotations.json plus this browser's edits (localStorage).
let tool = "pan";
let notes = [];            // {id, kind, pts: [[x, y]…], text, created, view: {light, mode, params, cx, cy, zoom}, value, unit}
let notesShown = true;
let pagePixelMm = 0;       // a scale drawn on a ruler in the photo (the page's screenlit:pixelSizeMm)
let draft = null;          // {kind, pts, hover}
let lastDrawn = null;      // the view the canvas shows: {cx, cy, zoom, W, H}
let profileData = null;    // the last profile: {len (mm or px), unit, heights, hunit}
const overlay = $("overlay");
const MEASURES = { ruler: "length", area: "area", profile: "profile", scale: "scale" };
const TWO_POINTS = new Set(["line", "profile", "scale"]);

const pixelMm = () => pagePixelMm || (info && info.pixel_size_mm) || 0;
const uuid = () => (crypto.randomUUID ? crypto.randomUUID() : Date.now().toString(16) + Math.random().toString(16).slice(2));

// Screen (canvas CSS px) ↔ image px, in a panel of the view v: the panel's origin on whole
// window pixels, as viewQuery asks the server for it (so the overlay sits on the pixels drawn).
function originOf(v, pan) {
  const snap = (t) => Math.round(t * v.zoom) / v.zoom;
  return [snap(v.cx - (pan.w / 2) / v.zoom), snap(v.cy - (v.H / 2) / v.zoom)];
}
function toScreen(v, pan, x, y) { const [ox, oy] = originOf(v, pan); return [pan.x + (x - ox) * v.zoom, (y - oy) * v.zoom]; }
function toImage(ev) {
  const b = canvas.getBoundingClientRect(), v = lastDrawn || { cx: state.cx, cy: state.cy, zoom: state.zoom, W: b.width, H: b.height };
  const px = ev.clientX - b.left, py = ev.clientY - b.top;
  const pan = panels(v.W).find((q) => px >= q.x && px < q.x + q.w) || panels(v.W)[0];
  const [ox, oy] = originOf(v, pan);
  return [ox + (px - pan.x) / v.zoom, oy + py / v.zoom];
}

function pathLength(pts) { let L = 0; for (let i = 1; i < pts.length; ++i) L += Math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]); return L; }
function polygonArea(pts) {  // the shoelace formula, px²
  let a = 0;
  for (let i = 0; i < pts.length; ++i) { const [x0, y0] = pts[i], [x1, y1] = pts[(i + 1) % pts.length]; a += x0 * y1 - x1 * y0; }
  return Math.abs(a) / 2;
}
// A measure's value in mm (or px when the pixel size is unknown), and its text.
function measureOf(kind, pts) {
  const mm = pixelMm(), u = mm ? "mm" : "px", f = mm || 1;
  if (kind === "ruler") {
    const L = pathLength(pts) * f;
    return { value: L, unit: u, text: (pts.length > 2 ? "length " : "distance ") + fmt(L, mm ? 3 : 1) + " " + u + (pts.length > 2 ? " (" + (pts.length - 1) + " segments)" : "") };
  }
  if (kind === "area") {
    const A = polygonArea(pts) * f * f, P = (pathLength(pts) + pathLength([pts[pts.length - 1], pts[0]])) * f;
    return { value: A, unit: u + "²", text: "area " + fmt(A, mm ? 3 : 0) + " " + u + "², perimeter " + fmt(P, mm ? 3 : 1) + " " + u };
  }
  if (kind === "profile" || kind === "scale") {
    const L = pathLength(pts) * f;
    return { value: L, unit: u, text: kind + " " + fmt(L, mm ? 3 : 1) + " " + u };
  }
  return null;
}

// ---- the W3C page ----
function svgOf(n) {
  const pts = n.pts.map((p) => fmt(p[0], 2) + "," + fmt(p[1], 2)).join(" ");
  const el = n.kind === "point" ? '<circle cx="' + fmt(n.pts[0][0], 2) + '" cy="' + fmt(n.pts[0][1], 2) + '" r="4"/>'
    : n.kind === "polygon" || n.kind === "area" ? '<polygon points="' + pts + '"/>' : '<polyline points="' + pts + '"/>';
  return '<svg xmlns="http://www.w3.org/2000/svg">' + el + "</svg>";
}
function toW3C() {
  const page = { "@context": "http://www.w3.org/ns/anno.jsonld", id: "urn:uuid:" + (notesPageId || (notesPageId = uuid())), type: "AnnotationPage",
    "screenlit:source": info.name };
  if (pagePixelMm) page["screenlit:pixelSizeMm"] = pagePixelMm;
  page.items = notes.map((n) => {
    const a = { id: n.id, type: "Annotation", motivation: MEASURES[n.kind] ? "describing" : n.text ? "commenting" : "highlighting",
      created: n.created, "screenlit:kind": n.kind,
      target: { type: "SpecificResource", source: info.name, selector: { type: "SvgSelector", value: svgOf(n) } },
      "screenlit:view": n.view };
    const m = MEASURES[n.kind] ? measureOf(n.kind, n.pts) : null;
    const text = [n.text, m ? m.text : ""].filter(Boolean).join(": ");
    if (text) a.body = { type: "TextualBody", value: text, format: "text/plain" };
    if (m) { a["screenlit:measure"] = n.kind === "ruler" ? (n.pts.length > 2 ? "length" : "distance") : MEASURES[n.kind]; a["screenlit:value"] = m.value; a["screenlit:unit"] = m.unit; }
    return a;
  });
  return page;
}
let notesPageId = "";
function fromW3C(page) {
  notesPageId = String(page.id || "").replace(/^urn:uuid:/, "");
  pagePixelMm = Number(page["screenlit:pixelSizeMm"]) > 0 ? Number(page["screenlit:pixelSizeMm"]) : 0;
  notes = (page.items || []).map((a) => {
    const svg = a.target && a.target.selector ? String(a.target.selector.value) : "";
    let pts = [];
    const c = svg.match(/cx="([-0-9.e+]+)"\s+cy="([-0-9.e+]+)"/);
    const pl = svg.match(/points="([^"]*)"/);
    if (c) pts = [[Number(c[1]), Number(c[2])]];
    else if (pl) pts = pl[1].trim().split(/\s+/).map((q) => q.split(",").map(Number));
    const kind = a["screenlit:kind"] || (c ? "point" : /<polygon/.test(svg) ? "polygon" : "line");
    let text = a.body && a.body.value ? String(a.body.value) : "";
    if (MEASURES[kind]) text = text.includes(": ") ? text.slice(0, text.lastIndexOf(": ")) : "";  // the measure is recomputed
    return { id: a.id, kind, pts, text, created: a.created, view: a["screenlit:view"] || null };
  }).filter((n) => n.pts.length && n.pts.every((p) => p.length === 2 && p.every(Number.isFinite)));
}

const storeKey = () => "screenlit-notes:" + location.pathname;
async function loadNotes() {
  try {
    let page = null;
    if (STATIC) {
      const kept = localStorage.getItem(storeKey());
      if (kept) page = JSON.parse(kept);
      else { const r = await fetch("annotations.json", { cache: "no-store" }); if (r.ok) page = await r.json(); }
    } else {
      const r = await fetch("/api/annotations?token=" + encodeURIComponent(TOKEN), { cache: "no-store" });
      if (!r.ok) throw new Error((await r.json()).error || "HTTP " + r.status);
      page = await r.json();
    }
    if (page) fromW3C(page);
    refreshDownload(JSON.stringify(toW3C(), null, 1));
  } catch (e) {
    say("the annotations could not be read: " + e.message, true);
  }
  listNotes();
}
let saving = Promise.resolve();
// The "annotations (JSON)" link: the page as it is now.
function refreshDownload(page) {
  const a = $("notes-download");
  if (a.href.startsWith("blob:")) URL.revokeObjectURL(a.href);
  a.href = URL.createObjectURL(new Blob([page], { type: "application/ld+json" }));
  a.download = info.name + ".annotations.json";
}
function saveNotes() {
  const page = JSON.stringify(toW3C(), null, 1);
  refreshDownload(page);
  window.screenlit.notesSaved = false;
  if (STATIC) {  // a static site cannot be written to: this browser keeps the edits
    try { localStorage.setItem(storeKey(), page); } catch (e) { /* private mode: the download link still has them */ }
    window.screenlit.notesSaved = true;
    return;
  }
  saving = saving.then(async () => {
    const r = await fetch("/api/annotations?token=" + encodeURIComponent(TOKEN), { method: "PUT", body: page,
      headers: { "Content-Type": "application/ld+json" } });
    const j = await r.json();
    if (!r.ok) say("the annotations were not saved: " + j.error, true);
    else { $("status").textContent = "saved " + j.annotations + " annotations to " + j.file; window.screenlit.notesSaved = true; }
  }).catch((e) => say("the annotations were not saved: " + e.message, true));
}

function currentView() {
  const params = {};
  for (const p of modeInfo(state.mode).params) params[p.name] = paramValue(p);
  return { light: state.light.map((v) => Number(fmt(v, 6))), mode: state.mode, params, cx: Number(fmt(state.cx, 2)), cy: Number(fmt(state.cy, 2)), zoom: Number(fmt(state.zoom, 5)) };
}

function finishDraft() {
  if (!draft) return;
  const need = draft.kind === "point" ? 1 : draft.kind === "polygon" || draft.kind === "area" ? 3 : 2;
  if (draft.pts.length < need) return;
  const d = draft;
  draft = null;
  if (d.kind === "scale") {  // a known length on a ruler in the photo: its mm give the pixel size
    pendingScale = d.pts;
    $("scale-row").hidden = false;
    $("scale-mm").focus();
    drawOverlay();
    return;
  }
  notes.push({ id: "urn:uuid:" + uuid(), kind: d.kind, pts: d.pts, text: $("note-text").value.trim(), created: new Date().toISOString(), view: currentView() });
  $("note-text").value = "";
  if (d.kind === "profile") showProfile(d.pts);
  showMeasure(notes[notes.length - 1]);
  listNotes();
  saveNotes();
  drawOverlay();
}
let pendingScale = null;
function setScale() {
  const mm = Number($("scale-mm").value), px = pendingScale ? pathLength(pendingScale) : 0;
  if (!(mm > 0) || !(px > 0)) { say("the scale: draw a line on a ruler in the photo, then give its length in mm", true); return; }
  pagePixelMm = mm / px;
  notes = notes.filter((n) => n.kind !== "scale");
  notes.push({ id: "urn:uuid:" + uuid(), kind: "scale", pts: pendingScale, text: fmt(mm, 4) + " mm on the ruler", created: new Date().toISOString(), view: currentView() });
  pendingScale = null;
  $("scale-row").hidden = true;
  say("");
  listNotes();
  saveNotes();
  drawOverlay();
}

function addVertex(ev) {
  const p = toImage(ev);
  if (!draft || draft.kind !== tool) draft = { kind: tool, pts: [] };
  const last = draft.pts[draft.pts.length - 1];
  if (last && Math.hypot(p[0] - last[0], p[1] - last[1]) * state.zoom < 3) { finishDraft(); return; }  // a double click
  draft.pts.push(p);
  if (draft.kind === "point" || (TWO_POINTS.has(draft.kind) && draft.pts.length === 2)) finishDraft();
  else { if (MEASURES[draft.kind]) showMeasure(draft); drawOverlay(); }
}
// A shape's points as shown: the one being drawn follows the pointer to its next vertex.
const shownPoints = (n) => (n === draft && n.hover ? n.pts.concat([n.hover]) : n.pts);
function hoverDraft(ev) { if (draft) { draft.hover = toImage(ev); if (MEASURES[draft.kind]) showMeasure(draft); drawOverlay(); } }
canvas.addEventListener("pointermove", (ev) => { if (!pointers.size && draft) hoverDraft(ev); });
canvas.addEventListener("dblclick", (ev) => { ev.preventDefault(); finishDraft(); });
document.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "INPUT" && ev.target.type === "text") { if (ev.key === "Enter") finishDraft(); return; }
  if (ev.key === "Enter") finishDraft();
  if (ev.key === "Escape") { draft = null; pendingScale = null; $("scale-row").hidden = true; drawOverlay(); }
});

function showMeasure(n) {
  const pts = shownPoints(n);
  const m = MEASURES[n.kind] && pts.length >= 2 ? measureOf(n.kind, pts) : null;
  $("measure-readout").textContent = m ? m.text + (pixelMm() ? "" : "  (pixel size unknown: the scale tool sets it)") : "";
  window.screenlit.measure = m;
}

async function showProfile(pts) {
  const c = $("profile-plot"), [a, b] = pts, L = pathLength(pts), n = Math.max(2, Math.min(4096, Math.ceil(L) + 1));
  try {
    const r = await fetch("/api/profile?" + new URLSearchParams({ token: TOKEN, x0: a[0], y0: a[1], x1: b[0], y1: b[1], n }), { cache: "no-store" });
    const j = await r.json();
    if (!r.ok) throw new Error(j.error);
    const mm = pixelMm();
    profileData = { len: L * (mm || 1), unit: mm ? "mm" : "px", heights: j.heights, hunit: j.units };
  } catch (e) { say("profile: " + e.message, true); return; }
  window.screenlit.profile = profileData;
  c.hidden = false;
  const g = c.getContext("2d"), hs = profileData.heights.filter((v) => v !== null);
  const lo = Math.min(...hs), hi = Math.max(...hs), pad = 22;
  g.fillStyle = "#000"; g.fillRect(0, 0, c.width, c.height);
  g.strokeStyle = "#fc3"; g.lineWidth = 1.5; g.beginPath();
  profileData.heights.forEach((v, i) => {
    if (v === null) return;
    const x = pad + (c.width - pad - 4) * i / (profileData.heights.length - 1), y = c.height - pad - (c.height - pad - 6) * (hi > lo ? (v - lo) / (hi - lo) : 0.5);
    if (i === 0) g.moveTo(x, y); else g.lineTo(x, y);
  });
  g.stroke();
  g.fillStyle = "#aaa"; g.font = "10px sans-serif";
  g.fillText(fmt(hi, 3) + " " + profileData.hunit, 2, 10);
  g.fillText(fmt(lo, 3), 2, c.height - pad);
  g.fillText("0", pad, c.height - 8);
  g.fillText(fmt(profileData.len, 2) + " " + profileData.unit, c.width - 70, c.height - 8);
}

function listNotes() {
  const ol = $("notes");
  ol.textContent = "";
  notes.forEach((n, i) => {
    const li = document.createElement("li");
    const m = MEASURES[n.kind] ? measureOf(n.kind, n.pts) : null;
    li.textContent = n.kind + (n.text ? " “" + n.text + "”" : "") + (m ? ": " + m.text : "");
    const go = document.createElement("button");
    go.textContent = "view"; go.title = "the light, mode and view it was drawn under";
    go.addEventListener("click", () => restoreView(n.view));
    const del = document.createElement("button");
    del.textContent = "×"; del.title = "delete";
    del.addEventListener("click", () => {
      notes.splice(i, 1);
      if (n.kind === "scale") pagePixelMm = 0;
      listNotes(); saveNotes(); drawOverlay();
    });
    li.append(go, del);
    ol.append(li);
  });
  const mm = pixelMm();
  $("scale-readout").textContent = mm ? "pixel " + fmt(mm * 1000, 3) + " µm" + (pagePixelMm ? " (drawn on a ruler)" : " (from the file)")
    : "pixel size unknown: draw a known length with the scale tool";
  $("scale-store").hidden = !(pagePixelMm > 0) || !!STATIC || info.format !== "rexr" || pagePixelMm === info.pixel_size_mm;
  window.screenlit.notes = notes.length;
}

function restoreView(v) {
  if (!v) return;
  if (v.mode && modeInfo(v.mode)) { state.mode = v.mode; state.params = Object.assign({}, v.params || {}); $("mode").value = state.mode; buildParams(); }
  for (const k of ["cx", "cy", "zoom"]) if (Number.isFinite(v[k]) && v[k] !== 0) state[k] = v[k];
  if (Array.isArray(v.light)) setLight(v.light, false);
  changed();
}

// A scale bar of 1, 2 or 5 × 10^k mm, 80–200 screen px long, bottom left of the panel.
function scaleBar(g, pan, v) {
  const mm = pixelMm();
  if (!mm) return;
  const pxPerMm = v.zoom / mm;
  let L = Math.pow(10, Math.floor(Math.log10(100 / pxPerMm)));
  for (const f of [1, 2, 5, 10]) if (f * L * pxPerMm >= 80) { L *= f; break; }
  const w = L * pxPerMm, x = pan.x + 16, y = v.H - 20;
  g.fillStyle = "rgba(0,0,0,0.55)"; g.fillRect(x - 6, y - 22, w + 12, 32);
  g.fillStyle = "#fff"; g.fillRect(x, y, w, 4);
  g.fillRect(x, y - 5, 1.5, 9); g.fillRect(x + w - 1.5, y - 5, 1.5, 9);
  g.font = "12px system-ui, sans-serif"; g.textAlign = "center";
  g.fillText(fmt(L, 4) + " mm", x + w / 2, y - 7);
  g.textAlign = "start";
  window.screenlit.scaleBar = { mm: L, px: w };
}

function drawShape(g, pan, v, n, colour) {
  const img = shownPoints(n), pts = img.map((p) => toScreen(v, pan, p[0], p[1]));
  if (!pts.length) return;
  g.strokeStyle = colour; g.fillStyle = colour; g.lineWidth = 2;
  if (n.kind === "point") {
    g.beginPath(); g.arc(pts[0][0], pts[0][1], 5, 0, 2 * Math.PI); g.stroke();
  } else {
    g.beginPath();
    pts.forEach((p, i) => (i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1])));
    if ((n.kind === "polygon" || n.kind === "area") && n !== draft) g.closePath();
    g.stroke();
    if (n.kind === "area" && n !== draft) { g.globalAlpha = 0.15; g.fill(); g.globalAlpha = 1; }
    for (const p of pts) g.fillRect(p[0] - 2, p[1] - 2, 4, 4);
  }
  const m = MEASURES[n.kind] && pts.length >= 2 ? measureOf(n.kind, img) : null;
  const label = [n.text, m ? m.text : ""].filter(Boolean).join(": ");
  if (label) {
    const [x, y] = pts[pts.length - 1];
    g.font = "13px system-ui, sans-serif";
    const w = g.measureText(label).width;
    g.fillStyle = "rgba(0,0,0,0.65)"; g.fillRect(x + 8, y - 16, w + 8, 20);
    g.fillStyle = "#fff"; g.fillText(label, x + 12, y - 2);
  }
}

// The overlay over the canvas: annotations, the measure being drawn, the scale bar, the split.
function drawOverlay(target) {
  const v = lastDrawn;
  const g = target || overlay.getContext("2d");
  if (!target) {
    const [W, H] = canvasSize();
    if (overlay.width !== W || overlay.height !== H) { overlay.width = W; overlay.height = H; }
    g.clearRect(0, 0, W, H);
  }
  if (!v) return;
  for (const [i, pan] of panels(v.W).entries()) {
    g.save();
    g.beginPath(); g.rect(pan.x, 0, pan.w, v.H); g.clip();
    if (notesShown) for (const n of notes) drawShape(g, pan, v, n, n.kind === "scale" ? "#6cf" : MEASURES[n.kind] ? "#fc3" : "#f6a");
    if (draft) drawShape(g, pan, v, draft, "#fff");
    if (pendingScale) drawShape(g, pan, v, { kind: "scale", pts: pendingScale }, "#6cf");
    if (notesShown) scaleBar(g, pan, v);
    if (compare.kind === "side") label(g, pan.x + pan.w - 28, 22, i ? "B" : "A");
    g.restore();
  }
  if (compare.kind === "split") {
    const x = Math.round(compare.split * v.W);
    g.fillStyle = "#fff"; g.fillRect(x - 1, 0, 2, v.H);
    label(g, x - 30, 22, "A"); label(g, x + 12, 22, "B");
  }
}
function label(g, x, y, t) {
  g.font = "bold 14px system-ui, sans-serif";
  g.fillStyle = "rgba(0,0,0,0.6)"; g.fillRect(x - 4, y - 15, 22, 20);
  g.fillStyle = "#fff"; g.fillText(t, x, y);
}

for (const b of document.querySelectorAll("#tools button")) {
  b.addEventListener("click", () => {
    finishDraft();  // a shape with its points (a ruler's two) is kept, not lost by the next tool
    tool = b.dataset.tool;
    draft = null;
    for (const o of document.querySelectorAll("#tools button")) o.classList.toggle("on", o === b);
    canvas.classList.toggle("drawing", tool !== "pan");
    drawOverlay();
  });
}
$("scale-set").addEventListener("click", setScale);
$("scale-store").addEventListener("click", async () => {
  $("status").textContent = "storing the scale in " + info.name + "…";
  try {
    const r = await fetch("/api/pixel-size?" + new URLSearchParams({ token: TOKEN, mm: String(pagePixelMm) }), { method: "POST" });
    const j = await r.json();
    if (!r.ok) throw new Error(j.error);
    info.pixel_size_mm = j.pixel_size_mm;
    $("status").textContent = "stored " + fmt(j.pixel_size_mm * 1000, 3) + " µm a pixel in " + j.file + " (" + fmt(j.seconds, 1) + " s)";
    window.screenlit.scaleStored = j.pixel_size_mm;
    listNotes();
  } catch (e) { say("the scale was not stored: " + e.message, true); }
});
$("scale-mm").addEventListener("keydown", (ev) => { if (ev.key === "Enter") setScale(); });
$("notes-show").addEventListener("click", () => {
  notesShown = !notesShown;
  $("notes-show").classList.toggle("on", notesShown);
  $("notes-show").textContent = notesShown ? "shown" : "hidden";
  drawOverlay();
});

// ---- compare -------------------------------------------------------------------------------
function swapSides() {
  for (const k of ["light", "mode", "params"]) { const t = state[k]; state[k] = other[k]; other[k] = t; }
}
function editSide(b) {
  if (compare.editingB !== b) { swapSides(); compare.editingB = b; }
  $("edit-a").classList.toggle("on", !b); $("edit-b").classList.toggle("on", b);
  $("mode").value = state.mode;
  buildParams();
  setLight(state.light, false);
  compareReadout();
}
function compareReadout() {
  const d = (s) => s.mode + " at " + s.light.map((v) => fmt(v, 3)).join(",");
  $("compare-readout").textContent = compare.kind === "off" ? "" : "A: " + d(sideA()) + "\nB: " + d(sideB());
}
$("compare").addEventListener("change", () => {
  const kind = $("compare").value;
  if (kind === "off") editSide(false);
  else if (compare.kind === "off") {  // B starts as a copy of A
    other.light = state.light.slice(); other.mode = state.mode; other.params = Object.assign({}, state.params);
  }
  compare.kind = kind;
  compareReadout();
  changed();
});
$("edit-a").addEventListener("click", () => { editSide(false); changed(); });
$("edit-b").addEventListener("click", () => { if (compare.kind !== "off") { editSide(true); changed(); } });
$("swap").addEventListener("click", () => { if (compare.kind !== "off") { swapSides(); editSide(compare.editingB); changed(); } });
$("split").addEventListener("input", () => { compare.split = Number($("split").value); changed(); });

// ---- start ------------------------------------------------------------------------------------
(async () => {
  try {
    if (STATIC) {
      info = await STATIC.info();
    } else {
      const r = await fetch("/api/info?token=" + encodeURIComponent(TOKEN), { cache: "no-store" });
      if (!r.ok) throw new Error("HTTP " + r.status);
      info = await r.json();
    }
    modelIn = info.loaded;
  } catch (e) {
    say("cannot read the file's description" + (STATIC ? "" : " from the server") + ": " + e.message, true);
    return;
  }
  $("title").textContent = info.name + " — " + info.width + "×" + info.height + " " + info.format +
    (info.format === "rexr" ? " (" + info.layout + ", order " + info.order + ")" : "");
  for (const m of info.modes) {
    const o = document.createElement("option");
    o.value = m.name; o.textContent = m.name;
    $("mode").append(o);
  }
  setLight(info.default_light, false);
  const fromLink = location.hash.length > 1;
  readHash();
  $("mode").value = state.mode;
  buildParams();
  drawHemisphere();
  $("compare").value = compare.kind;
  $("split").value = compare.split;
  $("edit-a").classList.toggle("on", !compare.editingB); $("edit-b").classList.toggle("on", compare.editingB);
  compareReadout();
  // Heights along a line need the file's height layer (screenlit shape --store), read by the server.
  $("tool-profile").hidden = !info.has_height || !!STATIC;
  loadNotes().then(() => drawOverlay());  // beside the first view, not before it
  if (!fromLink || !(state.zoom > 0)) fitView(); else changed();
})();
