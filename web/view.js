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
  const w = Math.ceil(W / k), h = Math.ceil(H / k);
  try {
    const query = viewQuery(W, H, k).toString();
    const tFetch = performance.now();
    const r = await fetchView(query);
    const tHeaders = performance.now();
    if (r.status !== 200) {
      if (r.status === 503) {  // the model is still being read: say so, ask again
        say(r.text, false);
        setTimeout(() => { dirty = true; if (!inFlight) render(); }, 250);
      } else {
        say(r.text, true);
      }
    } else {
      const bytes = r.bytes;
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
        s.lastServerMs = r.ms;
        s.lastLevel = r.level;
        s.provisional = r.provisional;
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
        $("status").textContent = w + "×" + h + " at " + fmt(state.zoom * 100, 1) + " %, level " + s.lastLevel +
          (s.provisional ? " (overview)" : "") + ", relit in " + fmt(s.lastServerMs, 0) + " ms";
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
function withText(png, pairs) {
  const enc = new TextEncoder(), chunks = [];
  for (const [k, v] of pairs) {
    const body = enc.encode("tEXt" + k + "\0" + v);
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
$("snapshot").addEventListener("click", async (e) => {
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
  if (!fromLink || !(state.zoom > 0)) fitView(); else changed();
})();
