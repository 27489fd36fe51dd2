// SPDX-License-Identifier: MIT
// screenlit's capture page. The server (`screenlit capture`) holds the plan and every
// photo; this page shows the patterns full screen, grabs one webcam frame per pattern (or
// asks the server to trigger a tethered camera), uploads it losslessly, and at the end
// shows the fitted result relit under a light dragged on a hemisphere.
// ?auto=1 runs the whole shoot without a click (kiosks, tests).
"use strict";

const params = new URLSearchParams(location.search);
const TOKEN = params.get("token") || "";
const AUTO = params.get("auto") === "1";
const $ = (id) => document.getElementById(id);
let session = "";
let plan = null;
let stream = null;
let cameraLost = false;
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// Every request carries the token and the session. A network error (not an HTTP answer) is
// retried: the server closes idle keep-alive connections, and a POST sent on one just as it
// closes fails in the browser without reaching the server. Every request here may be
// repeated safely (a photo sent twice is stored once, under its plan name).
async function api(path, opts = {}) {
  const sep = path.includes("?") ? "&" : "?";
  const headers = Object.assign({ "X-Screenlit-Session": session }, opts.headers || {});
  for (let attempt = 1; ; ++attempt) {
    try {
      return await fetch(path + sep + "token=" + encodeURIComponent(TOKEN), Object.assign({}, opts, { headers }));
    } catch (e) {
      if (attempt >= 4) throw new Error("the server does not answer (" + e.message + ")");
      await sleep(300 * attempt);
    }
  }
}

async function apiJson(path, opts) {
  const r = await api(path, opts);
  let body = {};
  try { body = await r.json(); } catch (e) { /* not JSON */ }
  if (!r.ok) throw new Error(body.error || ("HTTP " + r.status));
  return body;
}

function say(id, text, error = false) {
  const el = $(id);
  el.textContent = text;
  el.classList.toggle("error", error);
}

function show(step) {
  for (const s of ["setup", "shoot", "result"]) $(s).classList.toggle("hidden", s !== step);
  // The preview keeps playing, out of sight, while the patterns are shown; after the shoot
  // the camera is released.
  const video = $("video");
  video.classList.toggle("offstage", step === "shoot");
  video.classList.toggle("hidden", step === "result");
  if (step === "setup") $("setup").insertBefore(video, $("start").parentNode);
  else document.body.appendChild(video);
  if (step === "result" && stream) for (const t of stream.getTracks()) t.stop();
}

function report(message) {  // tell the server what happened here (kept in /status)
  api("/api/event", { method: "POST", body: message }).catch(() => {});
}


async function heartbeat() {
  for (;;) {
    try { await api("/status"); } catch (e) { /* the server may be busy fitting */ }
    await sleep(3000);
  }
}

async function setup() {
  try {
    session = (await apiJson("/api/claim", { method: "POST" })).session;
  } catch (e) {
    say("setup-message", "This shoot cannot start here: " + e.message, true);
    return;
  }
  heartbeat();
  plan = await apiJson("/api/plan");
  const steps = $("steps");
  steps.innerHTML = "";
  for (const s of plan.setup) {
    const li = document.createElement("li");
    li.textContent = s;
    steps.appendChild(li);
  }
  // The patterns are stretched to this screen: its shape must be the monitor's.
  const sw = Math.round(screen.width * devicePixelRatio), sh = Math.round(screen.height * devicePixelRatio);
  const li = document.createElement("li");
  const want = plan.monitor_px[0] / plan.monitor_px[1], have = sw / sh;
  li.textContent = "This screen is " + sw + " x " + sh + " pixels" + (Math.abs(have / want - 1) > 0.02
    ? ": not the shape of the configured monitor, so the patches would land elsewhere than planned. Use the monitor of the configuration."
    : ".");
  if (Math.abs(have / want - 1) > 0.02) li.className = "warn";
  steps.appendChild(li);
  if (plan.mode === "webcam") {
    try {
      stream = await navigator.mediaDevices.getUserMedia({
        video: { width: { ideal: 1920 }, height: { ideal: 1080 } }, audio: false });
    } catch (e) {
      say("setup-message", "No camera: " + e.name + " (" + e.message + "). Allow the camera and reload the page.", true);
      report("camera unavailable: " + e.name);
      return;
    }
    $("video").srcObject = stream;
    const track = stream.getVideoTracks()[0];
    track.addEventListener("ended", () => {
      cameraLost = true;
      report("the camera disappeared during the shoot");
    });
    await lockCamera(track);
  } else {
    $("video").classList.add("hidden");
    $("camera-note").textContent = "The server triggers the tethered camera for each pattern.";
  }
  const left = plan.items.filter((i) => !i.done).length;
  say("setup-message", left < plan.items.length
    ? "Resuming: " + left + " of " + plan.items.length + " photos left in round " + plan.round + "."
    : plan.items.length + " photos in round " + plan.round + ".");
  $("start").disabled = false;
  $("start").onclick = () => shoot();
  if (AUTO) shoot();
}

// Fixed exposure and white balance where the browser and camera allow it: let the camera
// settle on auto under the brightest pattern first, then freeze it.
async function lockCamera(track) {
  const caps = track.getCapabilities ? track.getCapabilities() : {};
  const fixed = [];
  const advanced = [];
  if ((caps.exposureMode || []).includes("manual")) { advanced.push({ exposureMode: "manual" }); fixed.push("exposure"); }
  if ((caps.whiteBalanceMode || []).includes("manual")) { advanced.push({ whiteBalanceMode: "manual" }); fixed.push("white balance"); }
  if ((caps.focusMode || []).includes("manual")) { advanced.push({ focusMode: "manual" }); fixed.push("focus"); }
  $("camera-note").textContent = fixed.length
    ? "The camera's " + fixed.join(", ") + " will be fixed for the shoot."
    : "This camera (or browser) does not let the page fix exposure and white balance: keep the room lighting constant; the gray card corrects the colour.";
  track.screenlitLock = advanced;
}

async function settleAndLock() {
  const track = stream && stream.getVideoTracks()[0];
  if (!track || !track.screenlitLock || !track.screenlitLock.length) return;
  $("pattern").src = "/pattern/" + plan.brightest + "?token=" + encodeURIComponent(TOKEN);
  await sleep(1500);
  try { await track.applyConstraints({ advanced: track.screenlitLock }); } catch (e) { report("could not fix exposure: " + e.message); }
}

// One frame of the camera, as a PNG. From the track itself (ImageCapture.grabFrame: a
// frame produced after this call) where the browser has it; else from the video element,
// which stays rendered (not display:none) during the shoot so that its frame is current.
async function grab() {
  if (cameraLost) throw new Error("the camera disappeared");
  const track = stream.getVideoTracks()[0];
  let source, w, h;
  if (typeof ImageCapture !== "undefined") {
    source = await new ImageCapture(track).grabFrame();
    w = source.width;
    h = source.height;
  } else {
    source = $("video");
    w = source.videoWidth;
    h = source.videoHeight;
  }
  if (!w || !h) throw new Error("the camera gives no picture");
  const canvas = document.createElement("canvas");
  canvas.width = w;
  canvas.height = h;
  canvas.getContext("2d").drawImage(source, 0, 0, w, h);
  if (source.close) source.close();
  return await new Promise((res, rej) => canvas.toBlob((b) => (b ? res(b) : rej(new Error("no frame"))), "image/png"));
}

function showPattern(item) {
  return new Promise((resolve, reject) => {
    const img = $("pattern");
    img.onload = () => resolve();
    img.onerror = () => reject(new Error("pattern " + item.index + " did not load"));
    img.src = "/pattern/" + item.index + "?token=" + encodeURIComponent(TOKEN) + "&r=" + plan.round;
  });
}

async function shoot() {
  $("start").disabled = true;
  show("shoot");
  try { await document.documentElement.requestFullscreen(); } catch (e) { /* not allowed here: the window will do */ }
  try {
    for (;;) {
      if (plan.mode === "webcam") await settleAndLock();
      for (const item of plan.items) {
        if (item.done) continue;
        $("progress").textContent = item.label + " (round " + plan.round + ")";
        await showPattern(item);
        await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
        await sleep(plan.settle_ms);
        if (plan.mode === "webcam") {
          const blob = await grab();
          await apiJson("/api/shot/" + item.index + "?r=" + plan.round,
            { method: "POST", body: blob, headers: { "Content-Type": "image/png" } });
        } else {
          await apiJson("/api/trigger/" + item.index + "?r=" + plan.round, { method: "POST" });
        }
        item.done = true;
      }
      $("pattern").removeAttribute("src");
      $("progress").textContent = "fitting…";
      await apiJson("/api/finish", { method: "POST" });
      const st = await waitWhileFitting();
      if (st.state === "done") break;
      if (st.state === "error") throw new Error(st.message);
      plan = await apiJson("/api/plan");  // adaptive: the next round's patterns
    }
  } catch (e) {
    if (document.fullscreenElement) document.exitFullscreen().catch(() => {});
    show("setup");
    say("setup-message", "The shoot stopped: " + e.message + ". Photos taken so far are kept; reload to resume.", true);
    report("shoot stopped: " + e.message);
    return;
  }
  if (document.fullscreenElement) document.exitFullscreen().catch(() => {});
  result();
}

async function waitWhileFitting() {
  for (;;) {
    const st = await apiJson("/status");
    $("progress").textContent = st.message || st.state;
    if (st.state !== "fitting") return st;
    await sleep(500);
  }
}

let relitBusy = false, relitWanted = null;
async function relight(l) {
  relitWanted = l;
  if (relitBusy) return;
  relitBusy = true;
  while (relitWanted) {
    const v = relitWanted;
    relitWanted = null;
    $("light-readout").textContent = "light " + v.map((x) => x.toFixed(3)).join(", ");
    const r = await api("/api/relit.png?light=" + v.map((x) => x.toFixed(4)).join(","));
    if (r.ok) {
      const url = URL.createObjectURL(await r.blob());
      const old = $("relit").src;
      $("relit").src = url;
      if (old.startsWith("blob:")) URL.revokeObjectURL(old);
    } else {
      say("result-message", "Relighting failed: HTTP " + r.status, true);
    }
  }
  relitBusy = false;
}

function drawHemisphere(x, y) {
  const c = $("hemisphere"), g = c.getContext("2d"), R = c.width / 2;
  g.clearRect(0, 0, c.width, c.height);
  const grad = g.createRadialGradient(R + x * R * 0.6, R - y * R * 0.6, 5, R, R, R);
  grad.addColorStop(0, "#fff");
  grad.addColorStop(1, "#223");
  g.fillStyle = grad;
  g.beginPath(); g.arc(R, R, R - 1, 0, 2 * Math.PI); g.fill();
  g.strokeStyle = "#555";
  for (const zen of [30, 60]) { g.beginPath(); g.arc(R, R, (R - 1) * Math.sin(zen * Math.PI / 180), 0, 2 * Math.PI); g.stroke(); }
  g.fillStyle = "#fc3";
  g.beginPath(); g.arc(R + x * (R - 1), R - y * (R - 1), 7, 0, 2 * Math.PI); g.fill();
}

function result() {
  show("result");
  api("/status").then((r) => r.json()).then((st) => say("result-message", st.message || ""));
  $("download").href = "/api/result.rexr?token=" + encodeURIComponent(TOKEN);
  const c = $("hemisphere");
  const move = (ev) => {
    const b = c.getBoundingClientRect(), R = b.width / 2;
    let x = (ev.clientX - b.left - R) / R, y = -(ev.clientY - b.top - R) / R;
    const r = Math.hypot(x, y);
    if (r > 0.99) { x *= 0.99 / r; y *= 0.99 / r; }
    drawHemisphere(x, y);
    relight([x, y, Math.sqrt(Math.max(0, 1 - x * x - y * y))]);
  };
  let dragging = false;
  c.addEventListener("pointerdown", (e) => { dragging = true; c.setPointerCapture(e.pointerId); move(e); });
  c.addEventListener("pointermove", (e) => { if (dragging) move(e); });
  c.addEventListener("pointerup", () => { dragging = false; });
  const x0 = 0.35, y0 = 0.25;
  drawHemisphere(x0, y0);
  relight([x0, y0, Math.sqrt(1 - x0 * x0 - y0 * y0)]);
}

document.addEventListener("visibilitychange", () => { if (document.hidden && plan) report("the page was hidden during the shoot"); });
setup().catch((e) => say("setup-message", "Error: " + e.message, true));
