// SPDX-License-Identifier: MIT
// End to end: `screenlit capture` + its page in headless Chromium with the fake camera.
// A whole shoot (auto=1), the files it leaves, the relit preview and the download, the
// security rules (token, one browser, upload checks, a finished shoot), a denied camera,
// and a tethered-camera shoot driven by a command. Screenshots of the pattern and result
// steps are written to WORKDIR for a person to look at.
//   node capture_test.cjs SCREENLIT_EXE CONFIG WORKDIR CHROMIUM
"use strict";
const { spawn, execFileSync } = require("child_process");
const fs = require("fs");
const path = require("path");
const puppeteer = require("puppeteer-core");
const { failures, check, sleep, waitFor, stop, base, tokenOf, get } = require("./lib.cjs");

const [SL, CONFIG, WORK, CHROMIUM] = process.argv.slice(2);

function startServer(out, extra = []) {
  return new Promise((resolve, reject) => {
    const settle = extra.includes("--settle-ms") ? [] : ["--settle-ms", "30"];
    const p = spawn(SL, ["capture", "--config", CONFIG, "--out", out, "--port", "0", ...settle, ...extra],
      { stdio: ["ignore", "pipe", "pipe"] });
    let text = "", err = "";
    p.stdout.on("data", (d) => {
      text += d;
      const m = text.match(/screenlit: open (http:\/\/[^\s]+)/);
      if (m && !p.url) { p.url = m[1]; resolve(p); }
    });
    p.stderr.on("data", (d) => { err += d; p.stderrSoFar = err; });
    p.on("exit", (code) => { p.code = code; p.stderrText = err; if (!p.url) reject(new Error("server exited " + code + ": " + err)); });
  });
}
async function status(srv) { return JSON.parse((await get(base(srv.url) + "/status?token=" + tokenOf(srv.url))).body); }

async function launch(userDir, fakeUi = true) {
  return puppeteer.launch({
    executablePath: CHROMIUM,
    headless: true,
    args: ["--headless", "--no-sandbox", "--disable-gpu", "--use-fake-device-for-media-stream",
      ...(fakeUi ? ["--use-fake-ui-for-media-stream"] : []), "--disable-background-networking",
      "--disable-component-update", "--disable-sync", "--no-first-run", "--user-data-dir=" + userDir,
      "--window-size=1280,800"],
    defaultViewport: { width: 1280, height: 800 },
  });
}

(async () => {
  fs.rmSync(path.join(WORK, "run"), { recursive: true, force: true });
  const run = path.join(WORK, "run");
  fs.mkdirSync(run, { recursive: true });

  // ---- a denied camera: the page says so, the server keeps going ------------------------
  {
    const srv = await startServer(path.join(run, "denied"));
    const browser = await launch(path.join(run, "chrome-denied"), false);
    const page = await browser.newPage();
    await page.browserContext().overridePermissions(base(srv.url), []);
    await page.goto(srv.url + "&auto=1");
    await waitFor(async () => (await page.$eval("#setup-message", (e) => e.textContent)).includes("No camera"), 20000, "the denial message");
    const msg = await page.$eval("#setup-message", (e) => e.textContent);
    await page.screenshot({ path: path.join(WORK, "capture_setup_denied.png") });
    check(msg.includes("No camera"), "denied camera: the page says '" + msg.slice(0, 70) + "'");
    const st = await status(srv);
    check(st.state === "waiting" && /camera unavailable/.test(st.message), "denied camera: /status " + st.state + ", '" + st.message + "'");
    await browser.close();
    check((await stop(srv)) === 3, "denied camera: the server stops cleanly, shoot unfinished (exit 3)");
  }

  // ---- the whole shoot with the fake camera ----------------------------------------------
  const out = path.join(run, "shoot");
  const srv = await startServer(out, ["--settle-ms", "300"]);  // slow enough to close the tab mid-shoot
  const B = base(srv.url), T = tokenOf(srv.url);
  check((await get(B + "/status")).status === 403, "no token: 403");
  check((await get(B + "/status?token=" + "0".repeat(32))).status === 403, "wrong token: 403");
  check((await get(B + "/api/plan?token=" + T)).status === 200, "the token opens the plan");

  const browser = await launch(path.join(run, "chrome"));
  const page = await browser.newPage();
  const consoleErrors = [];
  page.on("pageerror", (e) => consoleErrors.push(String(e)));
  const t0 = Date.now();
  await page.goto(srv.url + "&auto=1");
  await waitFor(async () => (await status(srv)).captured >= 4, 60000, "4 photos");
  await page.screenshot({ path: path.join(WORK, "capture_pattern.png") });
  const session = await page.evaluate("session");

  // Security while the shoot runs.
  const claim = await get(B + "/api/claim?token=" + T, { method: "POST", body: "" });
  check(claim.status === 409, "a second browser is refused while the first shoots (HTTP " + claim.status + ": " + claim.body.toString().slice(0, 60) + ")");
  const post = (i, body, type, sess = session) => get(B + "/api/shot/" + i + "?token=" + T,
    { method: "POST", body, headers: { "Content-Type": type, "X-Screenlit-Session": sess } });
  check((await post(1, "x", "image/png", "not-the-session")).status === 409, "an upload without the session: 409");
  check((await post(1, "hello", "text/plain")).status === 415, "an upload that is not an image type: 415");
  const bad = await post(1, Buffer.from("not a png at all"), "image/png");
  check(bad.status === 400 && /not a PNG/.test(bad.body), "bytes that are not an image: 400 (" + bad.body.toString().slice(0, 60) + ")");
  const tiny = Buffer.from("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNk+M9QDwADhgGAWjR9awAAAABJRU5ErkJggg==", "base64");
  const wrong = await post(1, tiny, "image/png");
  check(wrong.status === 400 && /did the camera change/.test(wrong.body), "a photo of the wrong size: 400 (" + wrong.body.toString().slice(0, 70) + ")");
  const huge = await post(2, Buffer.alloc(80 << 20, 1), "image/png");
  check(huge.status === 413 || huge.status === 400, "an 80 MiB upload is refused (HTTP " + huge.status + ")");
  check((await get(B + "/api/shot/99999?token=" + T, { method: "POST", body: tiny,
    headers: { "Content-Type": "image/png", "X-Screenlit-Session": session } })).status === 400, "an index outside the plan: 400");

  // A closed tab: the photos taken stay; after 10 s another browser takes the shoot over
  // and resumes at the first missing photo.
  await browser.close();
  const mid = await status(srv);
  check(mid.state === "capturing" && mid.captured > 0 && mid.captured < 25, "tab closed mid-shoot: " + mid.captured + " of 25 kept");
  const early = await get(B + "/api/claim?token=" + T, { method: "POST", body: "" });
  check(early.status === 409, "a new tab within 10 s of the closed one is refused (HTTP " + early.status + ")");
  await sleep(10500);
  const browser2 = await launch(path.join(run, "chrome2"));
  const page2 = await browser2.newPage();
  page2.on("pageerror", (e) => consoleErrors.push(String(e)));
  const page2Log = [];
  page2.on("console", (m) => page2Log.push(m.text()));
  page2.on("requestfailed", (r) => page2Log.push("request failed: " + r.url().replace(/token=[0-9a-f]+/, "token=…") + " " + (r.failure() || {}).errorText));
  await page2.goto(srv.url + "&auto=1");
  let done;
  try {
    done = await waitFor(async () => { const s = await status(srv); return s.state === "done" || s.state === "error" ? s : null; }, 240000, "the fit");
  } catch (e) {  // say where the page stands before failing
    console.log("page: setup '" + await page2.$eval("#setup-message", (x) => x.textContent) + "', progress '" +
      await page2.$eval("#progress", (x) => x.textContent) + "', status " + JSON.stringify(await status(srv)) +
      ", log " + JSON.stringify(page2Log.slice(-10)) + ", server stderr " + JSON.stringify((srv.stderrSoFar || "").slice(-600)));
    throw e;
  }
  const resumed = await page2.$eval("#setup-message", (e) => e.textContent);
  const session2 = await page2.evaluate("session");
  check(/^Resuming: \d+ of 25/.test(resumed), "the new tab resumes: '" + resumed + "'");
  check(done.state === "done", "the shoot is fitted: " + done.state + " (" + done.message + ") in " + ((Date.now() - t0) / 1000).toFixed(1) + " s");
  await page2.waitForFunction(() => { const i = document.getElementById("relit"); return i && i.naturalWidth > 0; }, { timeout: 60000 });
  // Drag the light on the hemisphere: the preview follows.
  const box = await (await page2.$("#hemisphere")).boundingBox();
  await page2.mouse.move(box.x + box.width * 0.5, box.y + box.height * 0.5);
  await page2.mouse.down();
  await page2.mouse.move(box.x + box.width * 0.25, box.y + box.height * 0.3, { steps: 4 });
  await page2.mouse.up();
  // Dragged to (-0.5, +0.4): left and up in the image.
  const readout = await waitFor(async () => {
    const t = await page2.$eval("#light-readout", (e) => e.textContent);
    const v = t.replace("light ", "").split(",").map(Number);
    return Math.abs(v[0] + 0.5) < 0.05 && Math.abs(v[1] - 0.4) < 0.05 ? t : null;
  }, 20000, "the dragged light");
  check(true, "the hemisphere widget follows the drag: " + readout);
  await sleep(1500);
  await page2.screenshot({ path: path.join(WORK, "capture_result.png") });
  check(consoleErrors.length === 0, "no script errors on the page (" + consoleErrors.join("; ") + ")");

  // What the shoot left: capture.json and every photo it names.
  const manifest = JSON.parse(fs.readFileSync(path.join(out, "capture.json")));
  const files = manifest.shots.map((s) => s.file).concat(manifest.black_frame ? [manifest.black_frame.file] : []);
  const missing = files.filter((f) => !fs.existsSync(path.join(out, f)));
  check(files.length === 25 && missing.length === 0, files.length + " photos named in capture.json, " + missing.length + " missing");
  const relit = await get(B + "/api/relit.png?light=0.3,0.2,0.93&token=" + T);
  check(relit.status === 200 && relit.body.slice(1, 4).toString() === "PNG", "the relit preview is served (" + relit.body.length + " bytes)");
  const rexr = await get(B + "/api/result.rexr?token=" + T);
  check(rexr.status === 200 && rexr.body.readUInt32LE(0) === 20000630, "the .rexr downloads (" + rexr.body.length + " bytes, EXR magic)");
  const late = await post(1, tiny, "image/png", session2);
  check(late.status === 409 && /finished/.test(late.body), "a finished shoot takes no more photos: 409");
  await browser2.close();
  check((await stop(srv)) === 0, "the server stops with exit 0 after a finished shoot");
  try {
    execFileSync(SL, ["capture", "--config", CONFIG, "--out", out, "--port", "0"], { stdio: "pipe" });
    check(false, "a finished shoot is not restarted");
  } catch (e) {
    check(e.status === 1 && /finished/.test(e.stderr.toString()), "a finished shoot is not restarted: " + e.stderr.toString().trim());
  }

  // ---- a tethered camera: the server runs the command per pattern ---------------------------
  {
    const photo = path.join(out, files[1]);
    const out2 = path.join(run, "tethered");
    const cmd = "oiiotool " + photo + " --ch R,G,B -o {file}";
    const s2 = await startServer(out2, ["--camera-command", cmd]);
    const B2 = base(s2.url), T2 = tokenOf(s2.url);
    const sess = JSON.parse((await get(B2 + "/api/claim?token=" + T2, { method: "POST", body: "" })).body).session;
    const plan = JSON.parse((await get(B2 + "/api/plan?token=" + T2)).body);
    check(plan.mode === "camera", "with --camera-command the page is told to trigger, not upload");
    let ok = true;
    for (const it of plan.items) {
      const r = await get(B2 + "/api/trigger/" + it.index + "?token=" + T2, { method: "POST", body: "", headers: { "X-Screenlit-Session": sess } });
      ok = ok && r.status === 200;
    }
    check(ok, "every trigger ran the command and stored its photo");
    await get(B2 + "/api/finish?token=" + T2, { method: "POST", body: "", headers: { "X-Screenlit-Session": sess } });
    const st = await waitFor(async () => { const s = await status(s2); return s.state === "done" || s.state === "error" ? s : null; }, 120000, "the tethered fit");
    check(st.state === "done", "the tethered shoot is fitted: " + st.message);
    const m2 = JSON.parse(fs.readFileSync(path.join(out2, "capture.json")));
    check(m2.shots.every((s) => s.file.endsWith(".jpg") && fs.existsSync(path.join(out2, s.file))), "the camera's photos are stored under the plan's names (.jpg)");
    await stop(s2);
  }

  // ---- a camera that sees what the screen shows: the simulator's photos -----------------
  // The page's getUserMedia is replaced by a canvas stream that shows, for the pattern on
  // screen, the simulator's photo of a glossy relief under that pattern (the same plan). The
  // shoot's fit must then match a direct `screenlit fit` of those photos.
  {
    const sim = path.join(run, "sim");
    execFileSync(SL, ["simulate", "--config", CONFIG, "--scene", "relief", "--material", "glossy",
      "--photo-format", "png", "--out", sim], { stdio: "pipe" });
    execFileSync(SL, ["fit", path.join(sim, "capture.json"), "-o", path.join(run, "direct.rexr")], { stdio: "pipe" });
    const simManifest = JSON.parse(fs.readFileSync(path.join(sim, "capture.json")));
    const photos = [simManifest.black_frame.file].concat(simManifest.shots.map((s) => s.file))
      .map((f) => "data:image/png;base64," + fs.readFileSync(path.join(sim, f)).toString("base64"));
    const out3 = path.join(run, "simshoot");
    const s3 = await startServer(out3, ["--settle-ms", "400"]);
    const b3 = await launch(path.join(run, "chrome-sim"));
    const p3 = await b3.newPage();
    await p3.evaluateOnNewDocument((photos) => {
      const imgs = photos.map((src) => { const i = new Image(); i.src = src; return i; });
      navigator.mediaDevices.getUserMedia = async () => {
        const c = document.createElement("canvas");
        c.width = 256; c.height = 192;
        const g = c.getContext("2d");
        const draw = () => {
          const p = document.getElementById("pattern");
          const m = p && (p.getAttribute("src") || "").match(/pattern\/(\d+)/);
          if (m && imgs[+m[1]].complete) g.drawImage(imgs[+m[1]], 0, 0);
          requestAnimationFrame(draw);
        };
        draw();
        return c.captureStream(30);
      };
    }, photos);
    await p3.goto(s3.url + "&auto=1");
    const st = await waitFor(async () => { const s = await status(s3); return s.state === "done" || s.state === "error" ? s : null; }, 240000, "the simulated shoot");
    check(st.state === "done", "the shoot through a simulated camera is fitted: " + st.message);
    await p3.waitForFunction(() => { const i = document.getElementById("relit"); return i && i.naturalWidth > 0; }, { timeout: 60000 });
    await sleep(1000);
    await p3.screenshot({ path: path.join(WORK, "capture_result_sim.png") });
    await b3.close();
    await stop(s3);
    // Relit by both, compared (0-255 of linear values).
    const L = "0.3,0.2,0.93";
    execFileSync(SL, ["relight", path.join(out3, "result.rexr"), "--light", L, "-o", path.join(run, "web.exr")]);
    execFileSync(SL, ["relight", path.join(run, "direct.rexr"), "--light", L, "-o", path.join(run, "direct.exr")]);
    const rms = Number(execFileSync("/usr/bin/python3", ["-c",
      "import sys, numpy as np, OpenImageIO as o\n" +
      "a, b = (o.ImageBuf(f).get_pixels(o.FLOAT) for f in sys.argv[1:3])\n" +
      "print(255 * float(np.sqrt(((a - b) ** 2).mean())))", path.join(run, "web.exr"), path.join(run, "direct.exr")],
      { encoding: "utf8" }));
    // Same photos, same fit: only what the browser does to a frame (canvas → stream →
    // ImageCapture → PNG) can differ; in Chromium that path is lossless.
    console.log("web shoot vs direct fit, relit at " + L + ": RMS " + rms.toFixed(3) + " (0-255)");
    check(rms < 3.0, "the web shoot's fit matches a direct fit of the same photos (RMS " + rms.toFixed(3) + " < 3)");
  }

  // ---- a full disk (a 300 KiB file-size limit): the photo is refused with 507, nothing half-written
  {
    const out5 = path.join(run, "fulldisk");
    const s5 = await new Promise((resolve, reject) => {
      const p = spawn("bash", ["-c", "ulimit -f 300; exec \"$0\" capture --config \"$1\" --out \"$2\" --port 0", SL, CONFIG, out5],
        { stdio: ["ignore", "pipe", "pipe"] });
      let text = "";
      p.stdout.on("data", (d) => { text += d; const m = text.match(/screenlit: open (http:\/\/[^\s]+)/); if (m && !p.url) { p.url = m[1]; resolve(p); } });
      p.on("exit", (code) => { p.code = code; if (!p.url) reject(new Error("server exited " + code)); });
    });
    const B5 = base(s5.url), T5 = tokenOf(s5.url);
    const sess = JSON.parse((await get(B5 + "/api/claim?token=" + T5, { method: "POST", body: "" })).body).session;
    const big = path.join(run, "big.png");
    execFileSync("oiiotool", ["--pattern", "noise:type=uniform:min=0:max=1:seed=3", "640x480", "3", "-d", "uint8", "-o", big]);
    const r = await get(B5 + "/api/shot/0?token=" + T5, { method: "POST", body: fs.readFileSync(big),
      headers: { "Content-Type": "image/png", "X-Screenlit-Session": sess } });
    check(r.status === 507 && /disk full/.test(r.body), "a full disk: HTTP " + r.status + " " + r.body.toString().slice(0, 90));
    const left = fs.readdirSync(path.join(out5, "images"));
    check(left.length === 0, "a full disk leaves no file in images/ (" + left.join(",") + ")");
    const st = await status(s5);
    check(st.captured === 0 && st.state === "waiting", "a full disk: the shoot is unchanged (" + st.state + ", " + st.captured + ")");
    await stop(s5);
  }

  // ---- adaptive: the page asks for the next round after each fit ------------------------
  // Driven over HTTP as the page does; the "camera" gives a different noise image per shot,
  // so the cross-validated error stays high and the loop asks for a second round.
  {
    const out4 = path.join(run, "adaptive");
    const s4 = await startServer(out4, ["--adaptive", "--threshold", "1", "--max-samples", "18"]);
    const B4 = base(s4.url), T4 = tokenOf(s4.url);
    const sess = JSON.parse((await get(B4 + "/api/claim?token=" + T4, { method: "POST", body: "" })).body).session;
    const hdr = { "X-Screenlit-Session": sess };
    const noise = (i) => {
      const f = path.join(run, "noise" + i + ".png");
      execFileSync("oiiotool", ["--pattern", "noise:type=uniform:min=0.1:max=0.9:seed=" + (i + 1), "64x48", "3", "-d", "uint8", "-o", f]);
      return fs.readFileSync(f);
    };
    const shootRound = async () => {
      const plan = JSON.parse((await get(B4 + "/api/plan?token=" + T4)).body);
      for (const it of plan.items)
        await get(B4 + "/api/shot/" + it.index + "?token=" + T4,
          { method: "POST", body: noise(plan.round * 100 + it.index), headers: Object.assign({ "Content-Type": "image/png" }, hdr) });
      await get(B4 + "/api/finish?token=" + T4, { method: "POST", body: "", headers: hdr });
      return waitFor(async () => { const s = await status(s4); return s.state !== "fitting" ? s : null; }, 120000, "an adaptive round");
    };
    const r1 = await shootRound();
    check(["waiting", "capturing"].includes(r1.state) && r1.round === 2 && r1.captured === 0 && r1.total === 10,
      "adaptive: after round 1 the server asks for round 2 (" + r1.total + " new photos: " + r1.message + ")");
    check(fs.existsSync(path.join(out4, "round_2", "capture.json")), "adaptive: round_2/ holds the next round's plan");
    const r2 = await shootRound();
    check(r2.state === "done", "adaptive: stops at --max-samples 18 after round 2 and writes the best round (" + r2.message + ")");
    check(fs.existsSync(path.join(out4, "result.rexr")), "adaptive: result.rexr written");
    await stop(s4);
  }

  console.log("screenshots: " + path.join(WORK, "capture_pattern.png") + " " + path.join(WORK, "capture_result.png") +
    " " + path.join(WORK, "capture_result_sim.png"));
  if (failures.length) { console.log(failures.length + " check(s) failed"); process.exit(1); }
})().catch((e) => { console.log("FAIL " + e.stack); process.exit(1); });
