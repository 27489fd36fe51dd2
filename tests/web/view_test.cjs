// SPDX-License-Identifier: MIT
// End to end: `screenlit view` + its page in headless Chromium. A simulated relief: the light
// dragged on the hemisphere and the canvas compared with `screenlit relight` for the same light;
// every mode renders, differs from relit, and gives relight's pixels (the snapshot) and the
// plugin's; the snapshot's metadata, the copied command, the link; a larger file under a small
// memory budget zoomed into a corner (levels read on demand); token and loopback; bad files; a
// file removed while served. Screenshots land in WORKDIR.
//   node view_test.cjs SCREENLIT_EXE CONFIG WORKDIR CHROMIUM PLUGIN_DIR
"use strict";
const { execFileSync, spawnSync } = require("child_process");
const fs = require("fs");
const os = require("os");
const path = require("path");
const { failures, check, sleep, waitFor, stop, base, tokenOf, get, maxDiff, codes, queryOf, launchChromium, settled, canvasPng } =
  require("./lib.cjs");
const startView = (file, extra) => require("./lib.cjs").startView(SL, file, extra);

const [SL, CONFIG, WORK, CHROMIUM, PLUGIN_DIR] = process.argv.slice(2);
const run = (args, opts = {}) => execFileSync(args[0], args.slice(1), Object.assign({ encoding: "utf8" }, opts));

const launch = (userDir, w, h) => launchChromium(CHROMIUM, userDir, w, h);

(async () => {
  const dir = path.join(WORK, "view");
  fs.rmSync(dir, { recursive: true, force: true });
  fs.mkdirSync(dir, { recursive: true });
  const f = (n) => path.join(dir, n);

  // ---- data: a glossy relief (256 x 192), and a larger one (1536 x 1152) ---------------------
  run([SL, "simulate", "--config", CONFIG, "--scene", "relief", "--material", "glossy", "--out", f("sim")]);
  // Without the reflectance layer, as in publish_test.cjs (brdf is then Lambert: it still differs from relit).
  run([SL, "fit", f("sim/capture.json"), "-o", f("relief.rexr"), "--no-reflectance"]);
  // The larger one from the same photos upscaled 6x (simulating at 1.8 MP takes minutes).
  fs.mkdirSync(f("bigsim/images"), { recursive: true });
  const lp = fs.readFileSync(f("sim/lights.lp"), "utf8").trim().split("\n");
  for (const line of lp.slice(1))
    run(["oiiotool", f("sim/" + line.split(" ")[0]), "--resize", "1536x1152", "-o", f("bigsim/" + line.split(" ")[0])]);
  fs.writeFileSync(f("bigsim/lights.lp"), lp.join("\n") + "\n");
  run([SL, "fit", f("bigsim/lights.lp"), "-o", f("big.rexr")]);
  const W = 256, H = 192;

  // ---- bad files: one line naming the file, before anything is served -------------------------
  fs.writeFileSync(f("bad.rexr"), "hello, not an image");
  for (const [name, what] of [[f("bad.rexr"), "not a relightable"], [f("missing.rexr"), "missing"]]) {
    const r = spawnSync(SL, ["view", name, "--port", "0"], { encoding: "utf8", timeout: 20000 });
    const lines = r.stderr.trim().split("\n");
    check(r.status !== 0 && r.status !== null && lines.length === 1 && lines[0].includes(path.basename(name)) && !/screenlit: open/.test(r.stdout),
      "view of a " + what + " file: exit " + r.status + ", one line: " + lines[0]);
  }

  // ---- the relief ------------------------------------------------------------------------------
  const srv = await startView(f("relief.rexr"));
  const B = base(srv.url), T = tokenOf(srv.url);
  check((await get(B + "/api/info")).status === 403, "no token: 403");
  check((await get(B + "/api/info?token=" + "0".repeat(32))).status === 403, "wrong token: 403");
  check((await get(B + "/api/info?token=" + T)).status === 200, "the token opens the description");
  const ext = Object.values(os.networkInterfaces()).flat().find((i) => i && i.family === "IPv4" && !i.internal);
  if (ext) {
    let refused = false;
    try { await fetch("http://" + ext.address + ":" + new URL(srv.url).port + "/?token=" + T, { signal: AbortSignal.timeout(3000) }); }
    catch (e) { refused = true; }
    check(refused, "not served on " + ext.address + " (loopback only)");
  } else {
    if (process.env.SCREENLIT_STRICT)
      check(false, "a non-loopback address to try the loopback-only binding on (SCREENLIT_STRICT: a skip is a failure)");
    else
      console.log("skip: no non-loopback address to try");
  }
  for (const [qs, want] of [["w=100000&h=100000", "outside 1-8192 a side"], ["w=8000&h=8000", "3840x2160 pixels"],
    ["w=100&h=100&scale=0", "invalid position or scale"], ["w=100&h=100&mode=x", "unknown mode 'x'"],
    ["w=100&h=100&mode=specular&ks=2", "ks=2 is outside 0-1 for mode specular"]]) {
    const r = await get(B + "/api/render?token=" + T + "&" + qs);
    check(r.status === 400 && r.body.toString().includes(want), "a bad view (" + qs + "): 400, " + r.body.toString().slice(0, 80));
  }
  const browser = await launch(f("chrome"), 1280, 800);
  const page = await browser.newPage();
  const pageErrors = [];
  page.on("pageerror", (e) => pageErrors.push(String(e)));
  await page.goto(srv.url);
  let st = await settled(page);
  check(st.firstViewMs > 0 && st.firstExactMs > 0, "first view " + st.firstViewMs.toFixed(0) + " ms after navigation, from the model " + st.firstExactMs.toFixed(0) + " ms");
  await page.click("#one");
  st = await settled(page, st.renders);
  // Drag the light on the hemisphere.
  const hemi = await page.$("#hemisphere");
  const hb = await hemi.boundingBox();
  const cx = hb.x + hb.width / 2, cy = hb.y + hb.height / 2;
  await page.mouse.move(cx + 10, cy - 5);
  await page.mouse.down();
  for (let k = 1; k <= 8; ++k) await page.mouse.move(cx + 10 + 7 * k, cy - 5 - 4 * k);
  await page.mouse.up();
  st = await settled(page, st.renders);
  let q = queryOf(st.lastQuery);
  check(Number(q.scale) === 1 && Number.isInteger(Number(q.x0)) && Number.isInteger(Number(q.y0)), "1:1 at whole pixels (x0 " + q.x0 + ", y0 " + q.y0 + ")");
  const light = q.light;
  const zen = Math.acos(Number(light.split(",")[2])) * 180 / Math.PI;
  check(zen > 20, "the drag moved the light to " + light + " (zenith " + zen.toFixed(1) + "°)");
  await page.screenshot({ path: path.join(WORK, "view_relit.png") });
  await canvasPng(page, f("canvas_relit.png"), q, W, H);
  run([SL, "relight", f("relief.rexr"), "--light", light, "-o", f("cli_relit.png")]);
  let d = maxDiff(f("canvas_relit.png"), f("cli_relit.png"));
  check(d.max <= codes(2), "canvas after the drag vs screenlit relight, same light: max " + (d.max * 255).toFixed(2) + "/255");

  // ---- every mode: renders, differs from relit, gives relight's and the plugin's pixels ---------
  const info = JSON.parse((await get(B + "/api/info?token=" + T)).body);
  const pointwise = new Set(["relit", "hsh", "lambert", "brdf", "normal", "albedo", "specular", "diffuse-gain"]);
  for (const m of info.modes) {
    if (m.name === "relit") continue;
    await page.select("#mode", m.name);
    if (m.name === "specular") {  // a non-default parameter through the page's slider
      await page.evaluate(() => { const e = document.getElementById("param-ks"); e.value = "0.5"; e.dispatchEvent(new Event("input")); });
    }
    st = await settled(page, st.renders);
    q = queryOf(st.lastQuery);
    const png = f("canvas_" + m.name + ".png");
    await canvasPng(page, png, q, W, H);
    if (["specular", "multi-light", "normal-unsharp"].includes(m.name)) await page.screenshot({ path: path.join(WORK, "view_" + m.name + ".png") });
    const vs = maxDiff(png, f("canvas_relit.png"));
    check(vs.mean > 1 / 255, m.name + ": renders and differs from relit (mean " + (vs.mean * 255).toFixed(2) + "/255)");
    const opts = m.params.flatMap((p) => ["--" + p.name, q[p.name]]);
    run([SL, "relight", f("relief.rexr"), "--light", light, "--mode", m.name, ...opts, "-o", f("cli_" + m.name + ".png")]);
    if (pointwise.has(m.name)) {
      d = maxDiff(png, f("cli_" + m.name + ".png"));
      check(d.max <= codes(2), m.name + ": canvas vs relight --mode: max " + (d.max * 255).toFixed(2) + "/255");
    } else if (m.name !== "multi-light") {  // filters: the canvas's edge is the window's, not the image's
      d = maxDiff(png, f("cli_" + m.name + ".png"), (W - 40) + "x" + (H - 40) + "+20+20");
      check(d.max <= codes(2), m.name + ": canvas vs relight --mode, 20 px from the edges: max " + (d.max * 255).toFixed(2) + "/255");
    }
    // The snapshot of the whole image at 1:1 is relight's image, for every mode.
    const sq = new URLSearchParams(q);
    Object.entries({ x0: 0, y0: 0, scale: 1, w: W, h: H }).forEach(([k, v]) => sq.set(k, String(v)));
    const snap = await get(B + "/api/snapshot.png?" + sq.toString());
    fs.writeFileSync(f("snap_" + m.name + ".png"), snap.body);
    d = maxDiff(f("snap_" + m.name + ".png"), f("cli_" + m.name + ".png"));
    check(snap.status === 200 && d.max <= codes(2), m.name + ": snapshot of the image vs relight --mode: max " + (d.max * 255).toFixed(2) + "/255");
    // The plugin, through oiiotool, with the parameters in the file name: relight's floats.
    const rest = m.params.map((p) => "&" + p.name + "=" + q[p.name]).join("");
    run([SL, "relight", f("relief.rexr"), "--light", light, "--mode", m.name, ...opts, "-o", f("cli_" + m.name + ".exr")]);
    run(["oiiotool", f("relief.rexr") + "?light=" + light + "&mode=" + m.name + rest, "--subimage", "0", "-o", f("plugin_" + m.name + ".exr")],
      { env: Object.assign({}, process.env, { OIIO_LIBRARY_PATH: PLUGIN_DIR }) });
    d = maxDiff(f("plugin_" + m.name + ".exr"), f("cli_" + m.name + ".exr"));
    check(d.max <= 1e-5, m.name + ": the plugin (?mode=" + m.name + rest + ") vs relight: max " + d.max.toExponential(1));
  }

  // ---- the snapshot link, the copied command, the link to the view -----------------------------
  await page.select("#mode", "specular");
  await page.evaluate(() => { const e = document.getElementById("param-exp"); e.value = "40"; e.dispatchEvent(new Event("input")); });
  st = await settled(page, st.renders);
  q = queryOf(st.lastQuery);
  await canvasPng(page, f("canvas_spec40.png"), q, W, H);
  const href = await page.$eval("#snapshot", (a) => a.getAttribute("href"));
  const snap = await get(B + href);
  fs.writeFileSync(f("snap_view.png"), snap.body);
  const meta = run(["oiiotool", "--info", "-v", f("snap_view.png")]);
  check(/screenlit:light: "?[-0-9.]+,/.test(meta) && /screenlit:mode: "?specular/.test(meta) && /exp=40/.test(meta),
    "the snapshot carries the light, mode and parameters (" + (meta.match(/screenlit:modeParams: .*/) || ["none"])[0] + ")");
  d = maxDiff(f("snap_view.png"), f("canvas_spec40.png"), W + "x" + H + "+" + -q.x0 + "+" + -q.y0, "");
  check(d.max <= codes(1), "the snapshot is the canvas: max " + (d.max * 255).toFixed(2) + "/255");
  const cmd = await page.$eval("#command", (e) => e.textContent);
  const relightCmd = cmd.split("\n")[0];
  check(/--mode specular --kd 0.4 --ks 0.5 --exp 40 -o /.test(relightCmd), "the copied command: " + relightCmd.slice(0, 120));
  spawnSync("bash", ["-c", relightCmd.replace(/^screenlit /, "'" + SL + "' ")], { cwd: dir });
  const outName = relightCmd.split(" -o ")[1].trim();
  d = maxDiff(f(outName), f("canvas_spec40.png"));
  check(d.max <= codes(2), "the copied relight command gives the canvas: max " + (d.max * 255).toFixed(2) + "/255");
  const oiioCmd = cmd.split("\n").filter((l) => l.startsWith("oiiotool"))[0] || "";
  check(/\?light=[-0-9.,]+&mode=specular&kd=0.4&ks=0.5&exp=40' -o/.test(oiioCmd), "the oiiotool name: " + oiioCmd.slice(0, 120));
  const link = page.url();
  const page2 = await browser.newPage();
  await page2.goto(link);
  const st2 = await settled(page2);
  await canvasPng(page2, f("canvas_link.png"), queryOf(st2.lastQuery), W, H);
  d = maxDiff(f("canvas_link.png"), f("canvas_spec40.png"));
  check(queryOf(st2.lastQuery).mode === "specular" && d.max <= codes(1), "the link reproduces the view: max " + (d.max * 255).toFixed(2) + "/255");
  await page2.close();
  check(pageErrors.length === 0, "no errors in the page (" + pageErrors.join("; ").slice(0, 200) + ")");
  await browser.close();
  check((await stop(srv)) === 0, "Ctrl-C (SIGTERM) stops the server cleanly");

  // ---- a larger file, 64 MiB of levels: zoom into a corner, levels read on demand ----------------
  {
    const s = await startView(f("big.rexr"), ["--memory-mb", "64"]);
    const bi = JSON.parse((await get(base(s.url) + "/api/info?token=" + tokenOf(s.url))).body);
    check(bi.kept_level >= 1, "1536x1152 in 64 MiB: levels from " + bi.kept_level + " of " + bi.levels + " in memory (" + bi.kept_mb.toFixed(1) + " MiB)");
    const br = await launch(f("chrome-big"), 800, 600);
    const pg = await br.newPage();
    await pg.goto(s.url);
    let bs = await settled(pg);
    const fitLevel = bs.lastLevel;
    // The wheel over the image's top-left corner (image pixel (40, 40) on the fitted view).
    const fq = queryOf(bs.lastQuery), box = await (await pg.$("#view")).boundingBox();
    await pg.mouse.move(box.x + (40 - fq.x0) / fq.scale, box.y + (40 - fq.y0) / fq.scale);
    const t0 = Date.now();
    for (let k = 0; k < 4; ++k) await pg.mouse.wheel({ deltaY: -500 });
    await waitFor(() => pg.evaluate(() => window.screenlit.lastLevel === 0 && !window.screenlit.provisional), 60000, "a full-resolution view");
    const sharpMs = Date.now() - t0;
    bs = await settled(pg, bs.renders);
    await pg.screenshot({ path: path.join(WORK, "view_zoomed.png") });
    check(bs.lastLevel === 0 && fitLevel >= 1, "zoomed into the top-left corner: level " + fitLevel + " → 0, first sharp view " + sharpMs + " ms after the wheel");
    const raw = await get(base(s.url) + "/api/snapshot.png?token=" + tokenOf(s.url) + "&x0=0&y0=0&scale=1&w=300&h=200&light=0.3,0.2,0.93&mode=relit");
    fs.writeFileSync(f("big_corner.png"), raw.body);
    run([SL, "relight", f("big.rexr"), "--light", "0.3,0.2,0.93", "-o", f("big_cli.png")]);
    d = maxDiff(f("big_corner.png"), f("big_cli.png"), "300x200+0+0");
    check(d.max <= codes(2), "a level read on demand is the file's: corner vs relight, max " + (d.max * 255).toFixed(2) + "/255");
    await br.close();
    await stop(s);
  }

  // ---- the other layouts and formats: the full layout, a .ptm, an .rti ---------------------------
  run([SL, "convert", f("relief.rexr"), "--layout", "full", "-o", f("full.rexr")]);
  run([SL, "convert", f("relief.rexr"), "-o", f("relief.ptm")]);
  run([SL, "convert", f("relief.rexr"), "-o", f("relief.rti")]);
  for (const name of ["full.rexr", "relief.ptm", "relief.rti"]) {
    const s = await startView(f(name));
    const B2 = base(s.url), T2 = tokenOf(s.url);
    await waitFor(async () => JSON.parse((await get(B2 + "/api/info?token=" + T2)).body).loaded, 30000, name + " loaded");
    for (const mode of ["relit", "normal", "specular"]) {
      const r = await get(B2 + "/api/snapshot.png?token=" + T2 + "&x0=0&y0=0&scale=1&w=" + W + "&h=" + H + "&light=0.4,-0.3,0.87&mode=" + mode);
      fs.writeFileSync(f("snap_" + name + "_" + mode + ".png"), r.body);
      run([SL, "relight", f(name), "--light", "0.4,-0.3,0.87", "--mode", mode, "-o", f("cli_" + name + "_" + mode + ".png")]);
      d = maxDiff(f("snap_" + name + "_" + mode + ".png"), f("cli_" + name + "_" + mode + ".png"));
      check(r.status === 200 && d.max <= codes(2), name + " " + mode + ": the viewer's view vs relight: max " + (d.max * 255).toFixed(2) + "/255");
    }
    await stop(s);
  }

  // ---- a file removed while served: a message on the page, not a hang ---------------------------
  {
    fs.copyFileSync(f("relief.rexr"), f("gone.rexr"));
    const s = await startView(f("gone.rexr"));
    const br = await launch(f("chrome-gone"), 1000, 700);
    const pg = await br.newPage();
    await pg.goto(s.url);
    await settled(pg);
    fs.rmSync(f("gone.rexr"));
    const hb2 = await (await pg.$("#hemisphere")).boundingBox();
    await pg.mouse.click(hb2.x + hb2.width * 0.7, hb2.y + hb2.height * 0.4);
    const msg = await waitFor(async () => { const t = await pg.$eval("#message", (e) => e.textContent); return /disappeared/.test(t) ? t : null; }, 10000, "the page's message");
    check(/gone\.rexr/.test(msg), "a removed file: the page says '" + msg.slice(0, 100) + "'");
    await pg.screenshot({ path: path.join(WORK, "view_gone.png") });
    await br.close();
    check((await stop(s)) === 0, "the server still stops cleanly");
  }

  console.log("screenshots: " + ["view_relit", "view_specular", "view_multi-light", "view_zoomed", "view_gone"].map((n) => path.join(WORK, n + ".png")).join(" "));
  if (failures.length) { console.log(failures.length + " check(s) failed"); process.exit(1); }
})().catch((e) => { console.log("FAIL " + e.stack); process.exit(1); });
