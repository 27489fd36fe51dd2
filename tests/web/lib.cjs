// SPDX-License-Identifier: MIT
// What the browser tests share: checks that count failures, waiting, the servers' URLs, stopping.
"use strict";
const failures = [];
function check(cond, what) {
  console.log((cond ? "ok   " : "FAIL ") + what);
  if (!cond) failures.push(what);
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function waitFor(fn, ms, what) {
  const until = Date.now() + ms;
  for (;;) {
    const v = await fn();
    if (v) return v;
    if (Date.now() > until) throw new Error("timed out waiting for " + what);
    await sleep(200);
  }
}
// SIGTERM (what Ctrl-C does for the servers) and the exit code.
function stop(srv) {
  return new Promise((resolve) => {
    if (srv.code !== undefined) return resolve(srv.code);
    srv.on("exit", (code) => resolve(code));
    srv.kill("SIGTERM");
  });
}
const base = (url) => url.split("/?")[0];
const tokenOf = (url) => new URL(url).searchParams.get("token");
// Node's fetch reuses kept-alive sockets; one the server closed after its 5 s keep-alive fails
// once ("fetch failed"): asked again on a fresh one.
async function get(url, opts) {
  let r;
  try { r = await fetch(url, opts); } catch (e) { if (!(e instanceof TypeError)) throw e; r = await fetch(url, opts); }
  return { status: r.status, body: Buffer.from(await r.arrayBuffer()) };
}

// ---- the viewer's tests (view_test.cjs, publish_test.cjs) ------------------------------------
const fs = require("fs");
const { spawn, spawnSync } = require("child_process");
// The largest and mean difference between two images (0..1), by oiiotool --diff; crops "WxH+X+Y"
// first. (oiiotool says only PASS for identical images.) cropB: a crop of b alone.
function maxDiff(a, b, crop, cropB) {
  const cut = (c) => ["--ch", "0,1,2", ...(c ? ["--cut", c] : [])];
  const r = spawnSync("oiiotool", [a, ...cut(crop), b, ...cut(cropB !== undefined ? cropB : crop), "--diff"], { encoding: "utf8" });
  const out = r.stdout || "";
  const m = out.match(/Max error\s*=\s*([0-9.eE+-]+)/);
  const mean = out.match(/Mean error\s*=\s*([0-9.eE+-]+)/);
  const same = !m && /PASS/.test(out);
  return { max: m ? Number(m[1]) : same ? 0 : NaN, mean: mean ? Number(mean[1]) : same ? 0 : NaN };
}
// Tolerances in 8-bit codes (oiiotool prints 2/255 as 0.00784314, a hair above).
const codes = (n) => (n + 0.01) / 255;
const queryOf = (q) => Object.fromEntries(new URLSearchParams(q));

function launchChromium(chromium, userDir, w, h) {
  const puppeteer = require("puppeteer-core");
  return puppeteer.launch({
    executablePath: chromium, headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
      "--disable-sync", "--no-first-run", "--user-data-dir=" + userDir, "--window-size=" + w + "," + h],
    defaultViewport: { width: w, height: h },
  });
}
// Waits until the page has drawn from the model at full resolution and no repaint is pending.
async function settled(page, after = 0) {
  await waitFor(() => page.evaluate((n) => window.screenlit.renders > n && !window.screenlit.provisional, after), 60000, "a render");
  let last = -1;
  for (;;) {
    const [n, coarse, prov] = await page.evaluate(() => [window.screenlit.renders, window.screenlit.coarse, window.screenlit.provisional]);
    if (n === last && !coarse && !prov) return page.evaluate(() => Object.assign({}, window.screenlit));
    last = n;
    await sleep(400);
  }
}
// The canvas's pixels over the image (image pixels [x, x+w) × [y, y+h) at 1:1) as a PNG file.
async function canvasPng(page, file, q, w, h) {
  const ox = -Number(q.x0), oy = -Number(q.y0);
  const data = await page.evaluate((ox, oy, w, h) => {
    const c = document.createElement("canvas");
    c.width = w; c.height = h;
    c.getContext("2d").drawImage(document.getElementById("view"), -ox, -oy);
    return c.toDataURL("image/png").split(",")[1];
  }, ox, oy, w, h);
  fs.writeFileSync(file, Buffer.from(data, "base64"));
}

// The page's last snapshot (window.screenlit.snapshotPng, after a click on #snapshot) into a file.
async function savedSnapshot(page, file) {
  await waitFor(() => page.evaluate(() => !!window.screenlit.snapshotPng), 10000, "the snapshot");
  const b64 = await page.evaluate(() => {
    const p = window.screenlit.snapshotPng;
    let s = "";
    for (let i = 0; i < p.length; ++i) s += String.fromCharCode(p[i]);
    return btoa(s);
  });
  fs.writeFileSync(file, Buffer.from(b64, "base64"));
}

// `screenlit view FILE --port 0 EXTRA…` started; resolves with the process once it printed its URL
// (p.url; p.code and p.stderrText once it exits).
function startView(sl, file, extra = []) {
  return new Promise((resolve, reject) => {
    const p = spawn(sl, ["view", file, "--port", "0", ...extra], { stdio: ["ignore", "pipe", "pipe"] });
    let text = "", err = "";
    p.stdout.on("data", (d) => {
      text += d;
      const m = text.match(/screenlit: open (http:\/\/[^\s]+)/);
      if (m && !p.url) { p.url = m[1]; resolve(p); }
    });
    p.stderr.on("data", (d) => { err += d; });
    p.on("exit", (code) => { p.code = code; p.stderrText = err; if (!p.url) reject(new Error("view exited " + code + ": " + err)); });
  });
}
// Python's plain http.server on DIR (a static site), on a free port: p.port; p.log holds what it
// logged (each request, on stderr).
function staticServer(dir) {
  return new Promise((resolve, reject) => {
    const p = spawn("/usr/bin/python3", ["-u", "-m", "http.server", "--bind", "127.0.0.1", "0", "-d", dir],
      { stdio: ["ignore", "pipe", "pipe"] });
    p.log = "";
    const seen = (d) => {
      p.log += d;
      const m = p.log.match(/port (\d+)/);
      if (m && !p.port) { p.port = Number(m[1]); resolve(p); }
    };
    p.stdout.on("data", seen);
    p.stderr.on("data", seen);
    p.on("exit", (code) => { p.code = code; if (!p.port) reject(new Error("http.server exited " + code)); });
  });
}

module.exports = { failures, check, sleep, waitFor, stop, base, tokenOf, get, maxDiff, codes, queryOf, launchChromium, settled,
  canvasPng, savedSnapshot, startView, staticServer };
