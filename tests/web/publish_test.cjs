// SPDX-License-Identifier: MIT
// End to end: `screenlit publish` + the published page, served by a plain static file server
// (Python's http.server), in headless Chromium. A simulated glossy relief in 64-px tiles (three
// levels): the canvas at 1:1 compared with `screenlit relight` for the same light and mode, in
// every mode the page offers; the fitted view drawn from a coarser level and the zoom fetching
// level 0's tiles; only the site's own files requested; the snapshot's pixels and metadata;
// bad input (one line, exit 1, nothing written) and an existing folder. Screenshots in WORKDIR.
//   node publish_test.cjs SCREENLIT_EXE CONFIG WORKDIR CHROMIUM
"use strict";
const { execFileSync, spawnSync } = require("child_process");
const fs = require("fs");
const path = require("path");
const { failures, check, waitFor, stop, maxDiff, codes, queryOf, launchChromium, settled, canvasPng, savedSnapshot, staticServer } = require("./lib.cjs");

const [SL, CONFIG, WORK, CHROMIUM] = process.argv.slice(2);
const run = (args, opts = {}) => execFileSync(args[0], args.slice(1), Object.assign({ encoding: "utf8" }, opts));


(async () => {
  const dir = path.join(WORK, "publish");
  fs.rmSync(dir, { recursive: true, force: true });
  fs.mkdirSync(dir, { recursive: true });
  const f = (n) => path.join(dir, n);
  const W = 256, H = 192;
  run([SL, "simulate", "--config", CONFIG, "--scene", "relief", "--material", "glossy", "--out", f("sim")]);
  // Without the reflectance layer: the page is compared with relight within a few codes, and a
  // lobe's highlight moves by more than that for a normal's last 16-bit code (e·δn of its value).
  run([SL, "fit", f("sim/capture.json"), "-o", f("relief.rexr"), "--no-reflectance"]);

  // ---- bad input, an existing folder ----------------------------------------------------------
  fs.writeFileSync(f("bad.rexr"), "hello, not an image");
  let r = spawnSync(SL, ["publish", f("bad.rexr"), "-o", f("badsite")], { encoding: "utf8" });
  let lines = r.stderr.trim().split("\n");
  check(r.status === 1 && lines.length === 1 && lines[0].includes("bad.rexr") && !fs.existsSync(f("badsite")) &&
    fs.readdirSync(dir).every((n) => !n.startsWith(".badsite")), "a bad file: exit 1, one line, nothing written: " + lines[0]);
  // 16-bit tiles (the page's pixels within 2/255 of relight's) and the default 8-bit ones.
  const out = run([SL, "publish", f("relief.rexr"), "-o", f("site"), "--tile", "64", "--bits", "16"]);
  const out8 = run([SL, "publish", f("relief.rexr"), "-o", f("site8"), "--tile", "64"]);
  console.log(out.trim() + "\n" + out8.trim());
  const rmse = Number(out.match(/relit RMSE of ([0-9.]+)/)[1]), rmse8 = Number(out8.match(/relit RMSE of ([0-9.]+)/)[1]);
  // The compact layout itself adds ~1.3 (0-255) to the fit; 8-bit codes of ~30 channels about as much again.
  check(rmse > 0 && rmse < 0.15 && rmse8 > rmse && rmse8 < 1.5,
    "the tiles add a relit RMSE of " + rmse + " (16 bits, < 0.15) and " + rmse8 + " (8 bits, < 1.5) at the sampled lights (0-255)");
  r = spawnSync(SL, ["publish", f("relief.rexr"), "-o", f("site")], { encoding: "utf8" });
  lines = r.stderr.trim().split("\n");
  check(r.status === 1 && lines.length === 1 && /exists/.test(lines[0]) && fs.existsSync(f("site/tiles/0/3_2.png")),
    "an existing site without --force: exit 1, one line, left as it was: " + lines[0]);
  const model = JSON.parse(fs.readFileSync(f("site/model.json"), "utf8"));
  check(model.levels.length === 3 && fs.readdirSync(f("site/tiles/0")).length === 12 && fs.readdirSync(f("site/tiles/2")).length === 1,
    "256x192 in 64-px tiles: levels " + JSON.stringify(model.levels) + ", 12 tiles at level 0, one at level 2");

  // ---- the page from a static server -----------------------------------------------------------
  const srv = await staticServer(f("site"));
  const url = "http://127.0.0.1:" + srv.port + "/";
  const browser = await launchChromium(CHROMIUM, f("chrome"), 900, 700);
  const page = await browser.newPage();
  const pageErrors = [];
  page.on("pageerror", (e) => pageErrors.push(String(e)));
  // At 40 % (2.5 image pixels per window pixel): level 1.
  const light = "0.6,-0.45,0.6608";  // 48.6° from the zenith: beyond the sampled cone, relit blends HSH and Lambert
  await page.goto(url + "#light=" + light + "&mode=relit&cx=128&cy=96&zoom=0.4");
  let st = await settled(page);
  const fitted = st.lastLevel;
  check(fitted === 1, "at 40 % the published page draws level " + fitted + " (1)");
  await page.screenshot({ path: path.join(WORK, "publish_fitted.png") });
  // 1:1 with the image in the middle: level 0, compared with relight in every mode.
  const modes = model.modes.map((m) => m.name);
  check(modes.join(",") === "relit,hsh,lambert,brdf,normal,albedo,specular,diffuse-gain", "modes " + modes.join(", "));
  const shots = {};
  for (const mode of modes) {
    const extra = mode === "specular" ? "&kd=0.5&ks=0.6&exp=40" : mode === "diffuse-gain" ? "&gain=3" : "";
    await page.goto("about:blank");
    await page.goto(url + "#light=" + light + "&mode=" + mode + extra + "&cx=128&cy=96&zoom=1");
    st = await settled(page);
    const q = queryOf(st.lastQuery);
    await canvasPng(page, f("canvas_" + mode + ".png"), q, W, H);
    const args = extra.split("&").filter(Boolean).flatMap((kv) => ["--" + kv.split("=")[0], kv.split("=")[1]]);
    run([SL, "relight", f("relief.rexr"), "--light", light, "--mode", mode, ...args, "-o", f("cli_" + mode + ".png")]);
    const d = maxDiff(f("canvas_" + mode + ".png"), f("cli_" + mode + ".png"));
    shots[mode] = f("canvas_" + mode + ".png");
    // 16-bit codes: the page computes what relight computes, from values within 1/65535 of each
    // channel's range, so within the viewer's own criterion (2/255 after sRGB).
    check(st.lastLevel === 0 && d.max <= codes(2) && d.mean <= codes(0.2),
      mode + " at 1:1 (level " + st.lastLevel + ") vs relight: max " + (d.max * 255).toFixed(2) + "/255, mean " + (d.mean * 255).toFixed(3) + "/255");
  }
  for (const mode of modes.filter((m) => m !== "relit")) {
    const d = maxDiff(shots[mode], shots.relit);
    check(d.max > codes(10), mode + " differs from relit (max " + (d.max * 255).toFixed(0) + "/255)");
  }
  // The snapshot: the view's pixels, and its metadata (the overlay off: the scale bar is not in the canvas).
  await page.click("#notes-show");
  await page.click("#snapshot");
  await savedSnapshot(page, f("snapshot.png"));
  const meta = run(["oiiotool", "--info", "-v", f("snapshot.png")]);
  const q = queryOf(st.lastQuery);
  const d = maxDiff(f("snapshot.png"), f("canvas_diffuse-gain.png"), W + "x" + H + "+" + -Number(q.x0) + "+" + -Number(q.y0), "");
  check(/screenlit:mode: "diffuse-gain"/.test(meta) && /screenlit:light: "0\.6/.test(meta) && /gain=3/.test(meta) && d.max === 0,
    "the snapshot: the canvas's pixels (max " + (d.max * 255).toFixed(1) + "/255), light, mode and parameters in its metadata");
  // The 8-bit site: relit within a few codes (each channel's range / 255; sRGB's slope near black).
  {
    const s8 = await staticServer(f("site8"));
    await page.goto("about:blank");
    await page.goto("http://127.0.0.1:" + s8.port + "/#light=" + light + "&mode=relit&cx=128&cy=96&zoom=1");
    const st8 = await settled(page);
    await canvasPng(page, f("canvas8_relit.png"), queryOf(st8.lastQuery), W, H);
    const d8 = maxDiff(f("canvas8_relit.png"), f("cli_relit.png"));
    check(d8.max <= codes(8) && d8.mean <= codes(0.6),
      "8-bit tiles, relit at 1:1 vs relight: max " + (d8.max * 255).toFixed(2) + "/255, mean " + (d8.mean * 255).toFixed(3) + "/255");
    await stop(s8);
  }
  // A site with a reflectance layer (the default fit of the glossy relief): the page adds the
  // stored lobes as relight does, in relit and brdf. A sharp lobe's highlight moves by e·δn of its
  // value for a normal's last 16-bit code, so a few pixels may differ by more than the codes above:
  // the mean is held to the same bound, the maximum to 12 codes (7 and 6 measured, relit and brdf).
  {
    run([SL, "fit", f("sim/capture.json"), "-o", f("lobes.rexr")]);
    const info = run([SL, "info", f("lobes.rexr")]);
    check(/reflectance/.test(info), "the default fit of the glossy relief has a reflectance layer");
    const outL = run([SL, "publish", f("lobes.rexr"), "-o", f("siteL"), "--tile", "64"]);
    const lobeModel = JSON.parse(fs.readFileSync(f("siteL/model.json"), "utf8"));
    check(lobeModel.bits === 16, "a site with lobes has 16-bit tiles (" + lobeModel.bits + "): " + outL.trim().split("\n").pop());
    const sL = await staticServer(f("siteL"));
    for (const mode of ["relit", "brdf"]) {
      await page.goto("about:blank");
      await page.goto("http://127.0.0.1:" + sL.port + "/#light=" + light + "&mode=" + mode + "&cx=128&cy=96&zoom=1");
      const stL = await settled(page);
      await canvasPng(page, f("canvasL_" + mode + ".png"), queryOf(stL.lastQuery), W, H);
      run([SL, "relight", f("lobes.rexr"), "--light", light, "--mode", mode, "-o", f("cliL_" + mode + ".png")]);
      const dL = maxDiff(f("canvasL_" + mode + ".png"), f("cliL_" + mode + ".png"));
      const dN = maxDiff(f("cliL_" + mode + ".png"), f("cli_" + (mode === "brdf" ? "lambert" : "relit") + ".png"));
      check(stL.lastLevel === 0 && dL.mean <= codes(0.2) && dL.max <= codes(12) && dN.max > codes(10),
        "with lobes, " + mode + " at 1:1 vs relight: max " + (dL.max * 255).toFixed(2) + "/255, mean " + (dL.mean * 255).toFixed(3) +
        "/255 (and it differs from the fit without lobes by up to " + (dN.max * 255).toFixed(0) + "/255)");
    }
    await stop(sL);
  }
  // Only the site's own files were asked for, and every one was there.
  const asked = [...srv.log.matchAll(/"GET ([^ ]+) HTTP[^"]*" (\d+)/g)].map((m) => [m[1], Number(m[2])]);
  const bad = asked.filter(([p, code]) => code !== 200 && code !== 304);
  check(asked.length > 10 && bad.length === 0 && asked.some(([p]) => p === "/tiles/0/3_2.png"),
    asked.length + " requests to the static server, all answered (" + JSON.stringify(bad.slice(0, 3)) + "), level-0 tiles among them");
  check(pageErrors.length === 0, "no errors in the page (" + pageErrors.join("; ").slice(0, 200) + ")");
  await browser.close();
  await stop(srv);
  console.log(failures.length ? failures.length + " FAILED" : "all passed");
  process.exit(failures.length ? 1 : 0);
})().catch((e) => { console.log("FAIL " + e.stack); process.exit(1); });
