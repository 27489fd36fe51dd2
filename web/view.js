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
let info = null;
// What the tests and the bench read: renders done, the last one's times and level.
// firstViewMs: the first picture (perhaps the preview); firstExactMs: the first from the model.
// coarse: the last view was a half-resolution one (a drag in progress).
window.screenlit = { renders: 0, lastMs: 0, lastServerMs: 0, lastLevel: -1, firstViewMs: -1, firstExactMs: -1, error: "", coarse: false };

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
function viewQuery(W, H, k = 1) {
  const scale = 1 / state.zoom;
  const w = Math.ceil(W / k), h = Math.ceil(H / k);
  // The window's origin on whole window pixels (at 1:1, on whole image pixels: crisp, and the
  // pixels relight gives).
  const snap = (v) => Math.round(v / scale) * scale;
  const q = new URLSearchParams({
    token: TOKEN, w, h, scale: String(scale * k),
    x0: String(snap(state.cx - (W / 2) * scale)), y0: String(snap(state.cy - (H / 2) * scale)),
    light: state.light.map((v) => fmt(v, 6)).join(","), mode: state.mode,
  });
  for (const p of modeInfo(state.mode).params) q.set(p.name, String(paramValue(p)));
  return q;
}

function paramValue(p) { return state.params[p.name] !== undefined ? state.params[p.name] : p.value; }

function writeHash() {
  const h = new URLSearchParams({
    light: state.light.map((v) => fmt(v, 5)).join(","), mode: state.mode,
    cx: fmt(state.cx, 2), cy: fmt(state.cy, 2), zoom: fmt(state.zoom, 5),
  });
  for (const p of modeInfo(state.mode).params) h.set(p.name, String(paramValue(p)));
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
  writeHash();
  updateCommand();
  dirty = true;
  if (!inFlight) render();
}

// While a pointer drags (the light, the image, a slider) views are asked at half the window's
// resolution, a quarter of the pixels to relight and send, and drawn scaled; the full one
// follows when the pointer is let go.
let interacting = false;
const coarseCanvas = document.createElement("canvas");

async function render() {
  if (!info) return;
  dirty = false;
  inFlight = true;
  const started = changedAt;
  const [W, H] = canvasSize();
  const k = interacting ? 2 : 1;
  const w = Math.ceil(W / k), h = Math.ceil(H / k);
  try {
    const query = viewQuery(W, H, k).toString();
    const tFetch = performance.now();
    const r = await fetch("/api/render?" + query, { cache: "no-store" });
    const tHeaders = performance.now();
    if (!r.ok) {
      let text = "HTTP " + r.status;
      try { text = (await r.json()).error || text; } catch (e) { /* not JSON */ }
      if (r.status === 503) {  // the model is still being read: say so, ask again
        say(text, false);
        setTimeout(() => { dirty = true; if (!inFlight) render(); }, 250);
      } else {
        say(text, true);
      }
    } else {
      const bytes = new Uint8ClampedArray(await r.arrayBuffer());
      const tBody = performance.now();
      if (bytes.length === w * h * 4) {
        if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
        const g = canvas.getContext("2d");
        if (k === 1) {
          g.putImageData(new ImageData(bytes, w, h), 0, 0);
        } else {
          coarseCanvas.width = w; coarseCanvas.height = h;
          coarseCanvas.getContext("2d").putImageData(new ImageData(bytes, w, h), 0, 0);
          g.clearRect(0, 0, W, H);
          g.imageSmoothingEnabled = true;
          g.drawImage(coarseCanvas, 0, 0, w * k, h * k);
        }
        const s = window.screenlit;
        s.phases = [tHeaders - tFetch, tBody - tHeaders, performance.now() - tBody];
        s.renders++;
        s.lastQuery = query;
        s.coarse = k > 1;
        s.lastMs = performance.now() - started;
        s.lastServerMs = Number(r.headers.get("X-Screenlit-Ms"));
        s.lastLevel = Number(r.headers.get("X-Screenlit-Level"));
        if (s.firstViewMs < 0) s.firstViewMs = performance.now();
        if (s.lastLevel < 0) {
          // The file's preview (the model at the default light) while the model loads.
          say("reading the model… (the preview meanwhile)", false);
          setTimeout(() => { dirty = true; if (!inFlight) render(); }, 250);
        } else {
          if (s.firstExactMs < 0) s.firstExactMs = performance.now();
          say("");
        }
        $("status").textContent = w + "×" + h + " at " + fmt(state.zoom * 100, 1) + " %, " +
          (s.lastLevel < 0 ? "preview" : "level " + s.lastLevel) + ", relit in " + fmt(s.lastServerMs, 0) + " ms";
      }
    }
  } catch (e) {
    say("the server does not answer (" + e.message + "): is screenlit view still running?", true);
  }
  inFlight = false;
  if (dirty) render();
}

function fitView() {
  const [w, h] = canvasSize();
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

function zoomAbout(px, py, factor) {
  const [w, h] = canvasSize();
  const ix = state.cx + (px - w / 2) / state.zoom, iy = state.cy + (py - h / 2) / state.zoom;
  state.zoom = Math.max(1 / 4096, Math.min(64, state.zoom * factor));
  state.cx = ix - (px - w / 2) / state.zoom; state.cy = iy - (py - h / 2) / state.zoom;
  changed();
}

function lightFromCanvas(ev) {
  const b = canvas.getBoundingClientRect(), R = Math.min(b.width, b.height) / 2;
  setLight(lightFromDisc((ev.clientX - b.left - b.width / 2) / R, -(ev.clientY - b.top - b.height / 2) / R));
}

canvas.addEventListener("pointerdown", (ev) => {
  canvas.setPointerCapture(ev.pointerId);
  pointers.set(ev.pointerId, { x: ev.clientX, y: ev.clientY, light: ev.shiftKey || ev.altKey });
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
  state.cx -= (ev.clientX - p.x) / state.zoom; state.cy -= (ev.clientY - p.y) / state.zoom;
  p.x = ev.clientX; p.y = ev.clientY;
  changed();
});
const release = (ev) => { pointers.delete(ev.pointerId); if (pointers.size < 2) pinchStart = null; };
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
$("copy").addEventListener("click", async () => {
  try { await navigator.clipboard.writeText($("command").textContent); $("status").textContent = "copied"; }
  catch (e) { $("status").textContent = "copy failed (" + e.message + "): select the text below"; }
});
window.addEventListener("resize", () => changed());

// ---- start ------------------------------------------------------------------------------------
(async () => {
  try {
    const r = await fetch("/api/info?token=" + encodeURIComponent(TOKEN), { cache: "no-store" });
    if (!r.ok) throw new Error("HTTP " + r.status);
    info = await r.json();
  } catch (e) {
    say("cannot read the file's description from the server: " + e.message, true);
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
  if (!fromLink || !(state.zoom > 0)) fitView(); else changed();
})();
