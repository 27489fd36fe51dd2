// SPDX-License-Identifier: MIT
// Driven by bench/view.sh: prints the viewer's figures (one run each; this machine is shared).
//   node view_bench.cjs SCREENLIT FILE CHROMIUM WORKDIR
"use strict";
const { spawn } = require("child_process");
const fs = require("fs");
const path = require("path");
const puppeteer = require("puppeteer-core");
const [SL, FILE, CHROMIUM, WORK] = process.argv.slice(2);
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
fs.mkdirSync(WORK, { recursive: true });

function peakMiB(pid) {
  const s = fs.readFileSync("/proc/" + pid + "/status", "utf8").match(/VmHWM:\s+(\d+)/);
  return s ? Number(s[1]) / 1024 : NaN;
}
async function waitFor(page, fn, arg, ms) {
  const until = Date.now() + ms;
  while (!(await page.evaluate(fn, arg))) { if (Date.now() > until) throw new Error("timeout"); await sleep(5); }
}
const median = (v) => { const s = [...v].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };

// A session: `screenlit view FILE EXTRA…`, or with `site` a published folder from a static server.
async function session(label, extra, site, opts = {}) {
  const browser = await puppeteer.launch({
    executablePath: CHROMIUM, headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--user-data-dir=" + path.join(WORK, "chrome-" + label),
      "--window-size=2200,1080"],
    defaultViewport: { width: 2180, height: 1080 },  // the canvas: 2180 − the 260 px panel ≈ 1900 × 1080
  });
  const page = await browser.newPage();
  await page.goto("about:blank");
  const t0 = Date.now();
  const srv = site
    ? spawn("/usr/bin/python3", ["-u", "-m", "http.server", "--bind", "127.0.0.1", "0", "-d", site], { stdio: ["ignore", "pipe", "pipe"] })
    : spawn(SL, ["view", FILE, "--port", "0", ...extra], { stdio: ["ignore", "pipe", "inherit"] });
  const url = await new Promise((resolve) => {
    let text = "";
    const seen = (d) => {
      text += d;
      const m = site ? text.match(/port (\d+)/) : text.match(/screenlit: open (http:\/\/\S+)/);
      if (m) resolve(site ? "http://127.0.0.1:" + m[1] + "/" : m[1]);
    };
    srv.stdout.on("data", seen);
    if (site) srv.stderr.on("data", () => {});
  });
  const tUrl = Date.now() - t0;
  const nav = Date.now();
  await page.goto(url);
  await waitFor(page, () => window.screenlit.firstViewMs > 0, null, 60000);
  const first = (await page.evaluate(() => window.screenlit.firstViewMs)) + (nav - t0);
  await waitFor(page, () => window.screenlit.firstExactMs > 0, null, 120000);
  const exact = (await page.evaluate(() => window.screenlit.firstExactMs)) + (nav - t0);
  const size = await page.evaluate(() => [document.getElementById("view").width, document.getElementById("view").height]);
  if (opts.compare) {  // the comparison on: every repaint relights A and B
    const n = await page.evaluate(() => window.screenlit.renders);
    await page.evaluate((k) => { const e = document.getElementById("compare"); e.value = k; e.dispatchEvent(new Event("change")); }, opts.compare);
    await waitFor(page, (n) => window.screenlit.renders > n && !window.screenlit.coarse, n, 30000);
    const m = await page.evaluate(() => window.screenlit.renders);
    await page.evaluate(() => document.getElementById("fit").click());  // side by side: the image fitted to a half
    await waitFor(page, (n) => window.screenlit.renders > n && !window.screenlit.coarse, m, 30000);
  }
  const notes = await page.evaluate(() => window.screenlit.notes || 0);
  // Light moves: a drag on the hemisphere, each step waited for.
  const hb = await (await page.$("#hemisphere")).boundingBox();
  const moves = [], server = [];
  await page.mouse.move(hb.x + hb.width * 0.55, hb.y + hb.height * 0.45);
  await page.mouse.down();
  for (let k = 0; k < 20; ++k) {
    const n = await page.evaluate(() => window.screenlit.renders);
    await page.mouse.move(hb.x + hb.width * (0.55 + 0.015 * k), hb.y + hb.height * (0.45 - 0.01 * k));
    await waitFor(page, (n) => window.screenlit.renders > n, n, 30000);
    const s = await page.evaluate(() => [window.screenlit.lastMs, window.screenlit.lastServerMs, window.screenlit.phases]);
    moves.push(s[0]); server.push(s[1]);
    if (process.env.PHASES) console.log("   phases " + s[2].map((v) => v.toFixed(0)).join(" ") + " total " + s[0].toFixed(0));
  }
  const u0 = Date.now(), nUp = await page.evaluate(() => window.screenlit.renders);
  await page.mouse.up();
  await waitFor(page, (n) => window.screenlit.renders > n && !window.screenlit.coarse, nUp, 30000);
  const full = Date.now() - u0;
  // Single light moves (a click, a key, a slider step): each repainted at full resolution.
  const single = [];
  for (let k = 0; k < 8; ++k) {
    const n = await page.evaluate(() => window.screenlit.renders);
    await page.evaluate((k) => setLight([0.3 + 0.03 * k, 0.2, 0.9]), k);
    await waitFor(page, (n) => window.screenlit.renders > n && !window.screenlit.coarse, n, 30000);
    single.push(await page.evaluate(() => window.screenlit.lastMs));
  }
  // A mode change (the model gathered already) and a zoom into the top-left corner.
  const q = Object.fromEntries(new URLSearchParams(await page.evaluate(() => window.screenlit.lastQuery)));
  const box = await (await page.$("#view")).boundingBox();
  await page.mouse.move(box.x + (60 - q.x0) / q.scale, box.y + (60 - q.y0) / q.scale);
  const z0 = Date.now();
  for (let k = 0; k < 3; ++k) await page.mouse.wheel({ deltaY: -600 });
  await waitFor(page, () => window.screenlit.lastLevel === 0, null, 120000);
  const sharp = Date.now() - z0;
  await page.screenshot({ path: path.join(WORK, "view_" + label + ".png") });
  const peak = site ? (await page.evaluate(() => performance.memory.usedJSHeapSize)) / (1 << 20) : peakMiB(srv.pid);
  const info = site ? Object.assign(JSON.parse(fs.readFileSync(path.join(site, "model.json"), "utf8")), { kept_level: 0, kept_mb: 0, load_s: 0 })
    : await page.evaluate(async () => (await fetch("/api/info" + location.search)).json());
  await browser.close();
  srv.kill("SIGTERM");
  console.log(`${label}: ${info.width}x${info.height} ${info.layout}, canvas ${size[0]}x${size[1]}, levels in memory from ${info.kept_level} (${info.kept_mb.toFixed(0)} MiB)` +
    (notes ? `, ${notes} annotations drawn` : "") + (opts.compare ? `, compare ${opts.compare}` : ""));
  console.log(`  URL printed            ${(tUrl / 1000).toFixed(2)} s after the command`);
  console.log(`  first relit view       ${(first / 1000).toFixed(2)} s ${site ? "(from the coarsest level's tile)" : "(the file's overview relit, half the window's resolution)"}`);
  console.log(`  first full view        ${(exact / 1000).toFixed(2)} s ${site ? "(the view's tiles in)" : "(the whole model in: read in " + info.load_s.toFixed(2) + " s)"}`);
  console.log(`  light move → painted   median ${median(moves).toFixed(0)} ms, max ${Math.max(...moves).toFixed(0)} ms (server relight+encode median ${median(server).toFixed(0)} ms), 20 moves while dragging (half resolution)`);
  console.log(`  one light move → full  median ${median(single).toFixed(0)} ms, max ${Math.max(...single).toFixed(0)} ms (${size[0]}x${size[1]}, 8 moves)`);
  console.log(`  let go → full view     ${full} ms (${size[0]}x${size[1]})`);
  console.log(`  zoom → full resolution ${sharp} ms`);
  console.log(site ? `  page's JS heap         ${peak.toFixed(0)} MiB (decoded tiles)` : `  server peak memory     ${peak.toFixed(0)} MiB`);
}

(async () => {
  if (process.env.SITE) {  // bench/view.sh PUBLISH=1: the published site, relit in the page
    await session("published", [], process.env.SITE);
    return;
  }
  if (process.env.ONLY_DEFAULT) {  // bench/view.sh SCHOLAR=1: the baseline of the same run
    await session("default", []);
    return;
  }
  if (process.env.SCHOLAR) {  // bench/view.sh SCHOLAR=1: with the file's annotations, then comparing
    await session("annotated", []);
    await session("split", [], null, { compare: "split" });
    await session("side-by-side", [], null, { compare: "side" });
    return;
  }
  await session("default", []);
  await session("memory-160", ["--memory-mb", "160"]);
})().catch((e) => { console.log("FAIL " + e.stack); process.exit(1); });
