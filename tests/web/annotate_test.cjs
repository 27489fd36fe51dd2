// SPDX-License-Identifier: MIT
// End to end: the scholar's tools of `screenlit view` and a published site, in headless Chromium.
// A simulated relief (its pixel size known: 0.3125 mm) with a stored height layer:
// - measure: a ruler, a polyline and an area at 1:1 and at the fitted zoom against the pixel size
//   (within 0.5 %); the scale bar; the height profile along a line against the height layer; a
//   scale drawn on a "ruler" (a known length), then stored into the file (its model unchanged);
// - annotate: a polygon with a label and a point, saved beside the file as a W3C Web Annotation
//   page, there again after a reload, in the snapshot (its pixels and its metadata);
// - compare: the split slider (A's pixels left of it, B's right, each relight's) and side by side,
//   kept in the link;
// - publish --iiif: the site shows the annotations and the scale; the manifest and image services
//   follow the IIIF Presentation 3 and Image API 3 rules, every tile they imply is there; Mirador 3
//   (a IIIF viewer, from its npm tarball: run.sh) shows the object and lists the annotations;
// no page errors, every request answered.
//   node annotate_test.cjs SCREENLIT_EXE CONFIG WORKDIR CHROMIUM
"use strict";
const { execFileSync, spawnSync } = require("child_process");
const fs = require("fs");
const path = require("path");
const { failures, check, waitFor, sleep, stop, get, maxDiff, codes, queryOf, launchChromium, settled, canvasPng, savedSnapshot, staticServer } = require("./lib.cjs");
const startView = (file) => require("./lib.cjs").startView(SL, file);
const { checkManifest, checkImageService } = require("./iiif_rules.cjs");

const [SL, CONFIG, WORK, CHROMIUM] = process.argv.slice(2);
const run = (args, opts = {}) => execFileSync(args[0], args.slice(1), Object.assign({ encoding: "utf8" }, opts));
const PY = "/usr/bin/python3";

// Every response of a page: failed requests and HTTP errors are listed.
function watch(page) {
  const w = { errors: [], bad: [], responses: 0, tiles: 0 };  // favicon.ico: the browser's own request
  page.on("pageerror", (e) => w.errors.push(String(e)));
  page.on("requestfailed", (r) => { if (!/^blob:|^data:/.test(r.url())) w.bad.push(r.url() + " failed: " + (r.failure() || {}).errorText); });
  page.on("response", (r) => {
    w.responses++;
    if (r.status() >= 400 && !/\/favicon\.ico$/.test(r.url())) w.bad.push(r.url() + " " + r.status());
    if (/\/iiif\/[a-z]+\/[^/]+\/[^/]+\/0\/default\.jpg$/.test(r.url())) w.tiles++;
  });
  return w;
}

(async () => {
  const dir = path.join(WORK, "annotate");
  fs.rmSync(dir, { recursive: true, force: true });
  fs.mkdirSync(dir, { recursive: true });
  const f = (n) => path.join(dir, n);
  run([SL, "simulate", "--config", CONFIG, "--scene", "relief", "--material", "glossy", "--out", f("sim")]);
  run([SL, "fit", f("sim/capture.json"), "-o", f("fit.rexr")]);
  run([SL, "shape", f("fit.rexr"), "-o", f("height.exr"), "--store", f("relief.rexr")]);
  const MM = 0.3125;  // the simulator's field width over its pixels (single_monitor.json)
  check(/pixel size\s+0\.3125 mm/.test(run([SL, "info", f("relief.rexr")])), "the relief's pixel size is 0.3125 mm");

  const srv = await startView(f("relief.rexr"));
  const browser = await launchChromium(CHROMIUM, f("chrome"), 1280, 800);
  let page = await browser.newPage();
  let w = watch(page);
  await page.goto(srv.url);
  let st = await settled(page);
  // ---- measure at the fitted zoom: a 400-px screen line is 400 / zoom image pixels ----------
  const box = await (await page.$("#view")).boundingBox();
  const zoom = 1 / Number(queryOf(st.lastQuery).scale);
  const at = async (x, y) => page.mouse.click(box.x + x, box.y + y);
  await page.click('[data-tool="ruler"]');
  await at(250, 300); await at(650, 300);
  let m = await page.evaluate(() => window.screenlit.measure);
  let want = 400 / zoom * MM;
  check(m && m.unit === "mm" && Math.abs(m.value - want) <= 0.005 * want,
    "ruler at " + (zoom * 100).toFixed(1) + " %: " + (m ? m.value.toFixed(3) : "none") + " mm, want " + want.toFixed(3) + " (within 0.5 %)");
  // The scale bar's white run on the overlay, measured in its pixels: its mm at this zoom.
  const bar = await page.evaluate(() => {
    const o = document.getElementById("overlay"), g = o.getContext("2d");
    const row = g.getImageData(0, o.height - 18, Math.min(o.width, 400), 1).data;
    let first = -1, last = -1;
    for (let x = 0; x < row.length / 4; ++x)
      if (row[4 * x] > 250 && row[4 * x + 1] > 250 && row[4 * x + 2] > 250 && row[4 * x + 3] > 250) { if (first < 0) first = x; last = x; }
    return { px: last - first + 1, mm: window.screenlit.scaleBar && window.screenlit.scaleBar.mm };
  });
  check(bar.mm > 0 && Math.abs(bar.px - bar.mm / MM * zoom) <= 1.5 && bar.px >= 80 && bar.px <= 200,
    "the scale bar: " + bar.mm + " mm, " + bar.px + " white pixels on the overlay (" + (bar.mm / MM * zoom).toFixed(1) + " px at this zoom and pixel size)");
  // ---- at 1:1: a polyline, an area, a label, a point ----------------------------------------
  await page.click("#one");
  st = await settled(page, st.renders);
  let q = queryOf(st.lastQuery);
  // Image pixel (x, y) at 1:1 is screen (x - x0, y - y0).
  const img = async (x, y) => page.mouse.click(box.x + x - Number(q.x0), box.y + y - Number(q.y0));
  await page.click('[data-tool="ruler"]');
  await img(40, 50); await img(200, 50); await img(200, 170);
  await page.keyboard.press("Enter");
  m = await page.evaluate(() => window.screenlit.measure);
  want = (160 + 120) * MM;
  check(m && Math.abs(m.value - want) <= 0.005 * want, "polyline at 1:1: " + (m ? m.value.toFixed(3) : "none") + " mm, want " + want.toFixed(3));
  await page.click('[data-tool="area"]');
  await img(60, 60); await img(160, 60); await img(160, 120); await img(60, 120);
  await page.keyboard.press("Enter");
  m = await page.evaluate(() => window.screenlit.measure);
  want = 100 * 60 * MM * MM;
  check(m && m.unit === "mm²" && Math.abs(m.value - want) <= 0.005 * want, "area: " + (m ? m.value.toFixed(3) : "none") + " mm², want " + want.toFixed(3));
  await page.click('[data-tool="polygon"]');
  await page.type("#note-text", "a crack — fissure");
  await img(120, 30); await img(150, 40); await img(140, 70);
  await page.keyboard.press("Enter");
  await page.click('[data-tool="point"]');
  await img(90, 140);
  // ---- the profile: the stored heights along the line -----------------------------------------
  await page.click('[data-tool="profile"]');
  await img(20, 96); await img(230, 96);
  const prof = await waitFor(() => page.evaluate(() => window.screenlit.profile), 10000, "the profile");
  // The height layer at those points (bilinear, pixel centres at +0.5), read with OIIO's Python.
  const expected = JSON.parse(run([PY, "-c", `
import json, sys, OpenImageIO as oiio, numpy as np
z = oiio.ImageBuf(sys.argv[1]).get_pixels(oiio.FLOAT)[:, :, 0]
n = ${prof.heights.length}
xs = [20 + (230 - 20) * i / (n - 1) - 0.5 for i in range(n)]
out = []
for x in xs:
    i = int(np.floor(x)); t = x - i
    out.append(float((1 - t) * z[95, i] + t * z[95, i + 1]) * 0.5 + float((1 - t) * z[96, i] + t * z[96, i + 1]) * 0.5)
print(json.dumps(out))`, f("height.exr")]));
  const dz = Math.max(...prof.heights.map((v, i) => Math.abs(v - expected[i])));
  const range = Math.max(...expected) - Math.min(...expected);
  check(prof.heights.length === 211 && prof.hunit === "mm" && dz <= 0.002 * Math.max(1, range) && range > 0.5,
    "the profile: " + prof.heights.length + " heights over " + prof.len.toFixed(2) + " " + prof.unit + ", within " + dz.toExponential(1) +
    " mm of the height layer (range " + range.toFixed(2) + " mm)");
  await page.click("#fit");
  st = await settled(page, st.renders);
  await page.evaluate(() => document.getElementById("profile-plot").scrollIntoView());
  await page.screenshot({ path: path.join(WORK, "annotate_measures.png") });
  // ---- saved beside the file, and there after a reload ------------------------------------------
  await waitFor(() => page.evaluate(() => window.screenlit.notesSaved), 10000, "the annotations saved");
  const side = f("relief.rexr.annotations.json");
  const saved = JSON.parse(fs.readFileSync(side, "utf8"));
  const kinds = saved.items.map((a) => a["screenlit:kind"]).join(",");
  check(saved.type === "AnnotationPage" && kinds === "ruler,ruler,area,polygon,point,profile" &&
    saved.items.every((a) => a.type === "Annotation" && a.target.selector.type === "SvgSelector" && a["screenlit:view"].light.length === 3) &&
    saved.items[3].body.value === "a crack — fissure",
    "saved as a W3C annotation page beside the file: " + kinds);
  await page.reload();
  st = await settled(page);
  await waitFor(() => page.evaluate(() => window.screenlit.notes > 0), 10000, "the annotations read again");
  const n = await page.evaluate(() => [window.screenlit.notes, document.querySelectorAll("#notes li").length]);
  check(n[0] === 6 && n[1] === 6, "after a reload the page has the " + n[0] + " annotations again");
  // ---- the scale from a ruler in the photo, stored into the file --------------------------------
  await page.click("#one");
  st = await settled(page, st.renders);
  q = queryOf(st.lastQuery);
  await page.click('[data-tool="scale"]');
  await img(30, 20); await img(230, 20);  // 200 px is "10 mm" on this ruler
  await page.type("#scale-mm", "10");
  await page.click("#scale-set");
  await page.click('[data-tool="ruler"]');
  await img(40, 100); await img(140, 100);
  await page.keyboard.press("Enter");
  m = await page.evaluate(() => window.screenlit.measure);
  check(m && Math.abs(m.value - 5) <= 0.005 * 5, "after a scale drawn on a 10 mm ruler (200 px), 100 px measure " + (m ? m.value.toFixed(4) : "none") + " mm");
  run([SL, "relight", f("relief.rexr"), "--light", "0.3,0.2,0.93", "-o", f("before.png")]);
  await page.click("#scale-store");
  const stored = await waitFor(() => page.evaluate(() => window.screenlit.scaleStored || window.screenlit.error), 30000, "the scale stored");
  check(stored === 0.05 && /pixel size\s+0\.05 mm/.test(run([SL, "info", f("relief.rexr")])),
    "the scale stored in the file: " + stored + " mm (screenlit info says so)");
  run([SL, "relight", f("relief.rexr"), "--light", "0.3,0.2,0.93", "-o", f("after.png")]);
  let d = maxDiff(f("before.png"), f("after.png"));
  check(d.max === 0, "the file's model is unchanged by storing the scale: max " + d.max);
  const hb = await (await page.$("#hemisphere")).boundingBox();
  await page.mouse.click(hb.x + hb.width * 0.7, hb.y + hb.height * 0.4);
  st = await settled(page, st.renders);
  check(!(await page.evaluate(() => window.screenlit.error)), "the page still relights from the rewritten file");
  // ---- compare: the split slider and side by side ------------------------------------------------
  await page.evaluate(() => { document.getElementById("compare-box").open = true; });
  await page.select("#compare", "split");
  await page.click("#edit-b");
  await page.select("#mode", "normal");
  st = await settled(page, st.renders);
  const qs = st.lastQueries.map(queryOf);
  check(qs.length === 2 && qs[0].mode === "relit" && qs[1].mode === "normal" && qs[0].light === qs[1].light,
    "split: A relit and B normal, the same light (" + qs.map((x) => x.mode).join(" | ") + ")");
  const W = 256, H = 192, cw = await page.evaluate(() => document.getElementById("view").width);
  const split = Math.round(0.5 * cw), sx = split + Number(qs[0].x0);  // the split in image pixels
  await page.evaluate(() => { document.getElementById("notes-show").click(); });  // the overlay off: the pixels alone
  await sleep(300);
  await canvasPng(page, f("split.png"), qs[0], W, H);
  run([SL, "relight", f("relief.rexr"), "--light", qs[0].light, "-o", f("split_a.png")]);
  run([SL, "relight", f("relief.rexr"), "--light", qs[0].light, "--mode", "normal", "-o", f("split_b.png")]);
  const left = maxDiff(f("split.png"), f("split_a.png"), (sx - 2) + "x" + H + "+0+0");
  const right = maxDiff(f("split.png"), f("split_b.png"), (W - sx - 2) + "x" + H + "+" + (sx + 2) + "+0");
  check(sx > 20 && sx < W - 20 && left.max <= codes(2) && right.max <= codes(2),
    "split at image x " + sx + ": A's side is relight's relit (max " + (left.max * 255).toFixed(1) + "/255), B's relight's normal (max " +
    (right.max * 255).toFixed(1) + "/255)");
  await page.evaluate(() => { document.getElementById("notes-show").click(); });
  const link = page.url();
  await page.click("#fit");
  st = await settled(page, st.renders);
  await page.evaluate(() => document.getElementById("compare-box").scrollIntoView());
  await page.screenshot({ path: path.join(WORK, "annotate_split.png") });
  await page.select("#compare", "side");
  st = await settled(page, st.renders);
  const qq = st.lastQueries.map(queryOf);
  check(qq.length === 2 && Number(qq[0].w) === Math.floor(cw / 2) && qq[0].x0 === qq[1].x0 && qq[1].mode === "normal",
    "side by side: two " + qq[0].w + "-px halves about the same centre (x0 " + qq[0].x0 + ", " + qq[1].x0 + ")");
  await page.screenshot({ path: path.join(WORK, "annotate_compare.png") });
  // The snapshot: what is shown, the annotations and measures in its metadata.
  await page.click("#snapshot");
  await savedSnapshot(page, f("snapshot.png"));
  const meta = run(["oiiotool", "--info", "-v", f("snapshot.png")]);
  check(/screenlit:annotations: .*a crack — fissure/.test(meta) && /screenlit:measures: .*mm/.test(meta) && /screenlit:compare: "?side; B: light [-0-9.,]+, mode normal/.test(meta),
    "the snapshot lists the annotations, the measures and the comparison in its metadata" + (failures.length ? "" : ""));
  if (!/screenlit:compare/.test(meta)) console.log(meta);
  const page2 = await browser.newPage();
  const w2 = watch(page2);
  await page2.goto(link);
  const st2 = await settled(page2);
  const q2 = st2.lastQueries.map(queryOf);
  check(q2.length === 2 && q2[1].mode === "normal" && (await page2.$eval("#compare", (e) => e.value)) === "split", "the link reproduces the comparison");
  await page2.close();
  check(w.errors.length + w2.errors.length === 0, "no errors in the viewer's pages (" + w.errors.concat(w2.errors).join("; ").slice(0, 200) + ")");
  check(w.bad.length + w2.bad.length === 0 && w.responses > 20, "every request answered (" + w.responses + " responses; " + w.bad.concat(w2.bad).join("; ").slice(0, 200) + ")");
  await page.close();
  await stop(srv);

  // ---- publish --iiif ---------------------------------------------------------------------------
  fs.mkdirSync(f("www"));
  const www = await staticServer(f("www"));
  const BASE = "http://127.0.0.1:" + www.port + "/coin/";
  const out = run([SL, "publish", f("relief.rexr"), "-o", f("www/coin"), "--tile", "64", "--iiif", BASE]);
  console.log(out.trim());
  check(fs.existsSync(f("www/coin/annotations.json")) && /IIIF: .*manifest\.json/.test(out), "publish --iiif: the annotations and a manifest in the site");
  // A sidecar that is not an annotation page: publish says so in one line and writes nothing.
  fs.copyFileSync(f("relief.rexr"), f("other.rexr"));
  fs.writeFileSync(f("other.rexr.annotations.json"), "{\"type\": \"AnnotationPage\", \"items\": [{\"type\": \"Annotation\"}]}");
  const bad = spawnSync(SL, ["publish", f("other.rexr"), "-o", f("www/other")], { encoding: "utf8" });
  const badLines = bad.stderr.trim().split("\n");
  check(bad.status === 1 && badLines.length === 1 && badLines[0].includes("other.rexr.annotations.json") && !fs.existsSync(f("www/other")),
    "a bad annotation page: publish exits 1 with one line, nothing written: " + badLines[0].slice(0, 140));
  page = await browser.newPage();
  w = watch(page);
  await page.goto(BASE + "index.html");
  st = await settled(page);
  const sn = await page.evaluate(() => [window.screenlit.notes, document.getElementById("scale-readout").textContent]);
  check(sn[0] === 8 && /50 µm \(drawn on a ruler\)/.test(sn[1]), "the published page shows the " + sn[0] + " annotations and the drawn scale (" + sn[1] + ")");
  await page.screenshot({ path: path.join(WORK, "annotate_published.png") });
  const fetchJson = async (u) => { const r = await get(u); return { status: r.status, json: JSON.parse(r.body.toString()) }; };
  const man = await fetchJson(BASE + "manifest.json");
  const problems = checkManifest(man.json, BASE + "manifest.json");
  let tilesChecked = 0;
  for (const svc of (man.json.items || []).flatMap((c) => c.items[0].items[0].body.items.map((b) => b.service[0]))) {
    const inf = await fetchJson(svc.id + "/info.json");
    const r = await checkImageService(inf.json, svc.id, async (u) => get(u));
    problems.push(...r.problems);
    tilesChecked += r.tiles;
  }
  check(man.status === 200 && problems.length === 0 && tilesChecked > 0,
    "the IIIF manifest and its 3 image services follow the Presentation 3 / Image API 3 rules; " + tilesChecked +
    " tiles and sizes fetched at their sizes (" + problems.slice(0, 3).join("; ") + ")");
  const canvasNotes = (man.json.items[0].annotations || [])[0];
  check(canvasNotes && canvasNotes.items.length === 8 && canvasNotes.items.every((a) => a.target.source === man.json.items[0].id),
    "the manifest's canvas carries the 8 annotations");
  check(w.errors.length === 0 && w.bad.length === 0, "the published page: no errors, every request answered (" + w.bad.concat(w.errors).join("; ").slice(0, 200) + ")");
  // ---- a IIIF viewer (Mirador 3) opens the manifest: the image from the tiles, the annotations ----
  fs.mkdirSync(f("www/mirador"));
  fs.copyFileSync(path.join(WORK, "mirador/package/dist/mirador.min.js"), f("www/mirador/mirador.min.js"));
  fs.writeFileSync(f("www/mirador/index.html"), '<!doctype html><meta charset="utf-8"><body style="margin:0">' +
    '<div id="m" style="position:absolute;inset:0"></div><script src="mirador.min.js"></script><script>' +
    'Mirador.viewer({ id: "m", windows: [{ manifestId: "' + BASE + 'manifest.json", sideBarOpen: true, sideBarPanel: "annotations" }],' +
    ' window: { defaultSideBarPanel: "annotations", sideBarOpenByDefault: true }, workspaceControlPanel: { enabled: false } });</script>');
  const mp = await browser.newPage();
  const mw = watch(mp);
  await mp.goto("http://127.0.0.1:" + www.port + "/mirador/index.html");
  // The annotations panel lists them; the canvas (OpenSeadragon's, WebGL) is measured in a screenshot.
  await waitFor(() => mp.evaluate(() => /a crack — fissure/.test(document.body.innerText) && !!document.querySelector(".openseadragon-canvas")),
    30000, "Mirador listing the annotations");
  await waitFor(() => mw.tiles > 0, 30000, "Mirador asking for tiles");
  await sleep(4000);  // OpenSeadragon fades finer tiles in
  await mp.screenshot({ path: path.join(WORK, "annotate_mirador.png") });
  const osd = await (await mp.$(".openseadragon-canvas")).boundingBox();
  const stats = run(["oiiotool", path.join(WORK, "annotate_mirador.png"), "--cut",
    Math.floor(osd.width) + "x" + Math.floor(osd.height) + "+" + Math.ceil(osd.x) + "+" + Math.ceil(osd.y), "--printstats"]);
  // Drawn: not a blank viewer (its background is one flat grey), the object's contrast.
  const mean = (stats.match(/StdDev:\s*([0-9.]+)\s+([0-9.]+)\s+([0-9.]+)/) || []).slice(1).map(Number);
  const ours = mw.bad.filter((u) => u.startsWith(BASE));
  check(mean.length === 3 && mean.every((v) => v > 0.1) && ours.length === 0 && mw.errors.length === 0,
    "Mirador 3 opens the manifest: " + mw.tiles + " IIIF tiles and sizes fetched, the canvas drawn (standard deviation " + mean.map((v) => v.toFixed(2)).join(", ") +
    "), the annotations listed, every request to the site answered (" + ours.concat(mw.errors).join("; ").slice(0, 200) + ")");
  await browser.close();
  await stop(www);
  console.log("screenshots: " + ["annotate_measures", "annotate_split", "annotate_compare", "annotate_published", "annotate_mirador"].map((x) => path.join(WORK, x + ".png")).join(" "));
  if (failures.length) { console.log(failures.length + " check(s) failed"); process.exit(1); }
})().catch((e) => { console.log("FAIL " + e.stack); process.exit(1); });
