// SPDX-License-Identifier: MIT
// screenlit's published viewer (`screenlit publish`): the page of `screenlit view`, relit here in
// the browser instead of on a server. The site holds model.json (the model's description and
// each tile channel's range), lights.bin (the model's basis weights and the blend's α on a grid
// of light directions, computed by screenlit's core, so no HSH is evaluated here) and
// tiles/L/X_Y.png (the model at level L: its channels as 8-bit codes, three to an RGB strip).
// A view is computed as the server computes it: the level with 1–2 of its pixels per window
// pixel, the nearest level pixel of each window pixel, the mode's formula (docs/viewer.md).
// view.js calls ScreenlitStatic.info() and .render(query) where it would ask the server.
"use strict";

window.ScreenlitStatic = (() => {
  let M = null;          // model.json
  let grid = null;       // Float32Array [n][n][terms + 1]
  const tiles = new Map();   // "L/tx/ty" → {w, h, data (RGBA codes), pos}, or "loading", or "failed"
  let loading = 0;
  const queue = [];
  const api = { onTile: null };

  function key(L, tx, ty) { return L + "/" + tx + "/" + ty; }

  async function decode(L, tx, ty) {
    const r = await fetch("tiles/" + L + "/" + tx + "_" + ty + ".png");
    if (!r.ok) throw new Error("tiles/" + L + "/" + tx + "_" + ty + ".png: HTTP " + r.status);
    const bmp = await createImageBitmap(await r.blob(), { colorSpaceConversion: "none", premultiplyAlpha: "none" });
    const c = document.createElement("canvas");
    c.width = bmp.width; c.height = bmp.height;
    const g = c.getContext("2d", { willReadFrequently: true });
    g.drawImage(bmp, 0, 0);
    const t = { w: bmp.width, h: bmp.height / M.strips, data: g.getImageData(0, 0, bmp.width, bmp.height).data };
    // Where each byte of a pixel's channels is, from the pixel's first: strip (3 bytes each) and component.
    const nb = (M.channels + 6 + (M.azimuths || 0) + (M.lobes || 0)) * (M.bits / 8);
    t.pos = new Int32Array(nb);
    for (let b = 0; b < nb; ++b) t.pos[b] = ((b / 3) | 0) * t.w * t.h * 4 + (b % 3);
    return t;
  }

  // At most six tiles in flight; each one that arrives asks view.js to repaint.
  function pump() {
    while (loading < 6 && queue.length) {
      const [L, tx, ty] = queue.shift();
      const k = key(L, tx, ty);
      loading++;
      decode(L, tx, ty).then((t) => { tiles.set(k, t); }, (e) => { tiles.set(k, "failed"); console.error(e); })
        .finally(() => { loading--; pump(); if (api.onTile) api.onTile(); });
    }
  }
  function want(L, tx, ty) {
    const k = key(L, tx, ty);
    if (tiles.has(k)) { const t = tiles.get(k); return t && t.data ? t : null; }  // asked for, or failed
    tiles.set(k, "loading");
    queue.push([L, tx, ty]);
    pump();
    return null;
  }

  api.info = async () => {
    const r = await fetch("model.json");
    if (!r.ok) throw new Error("model.json: HTTP " + r.status);
    M = await r.json();
    if (M.screenlit_published !== 1) throw new Error("model.json: not a screenlit published model");
    const b = await fetch(M.grid.file);
    grid = new Float32Array(await b.arrayBuffer());
    if (grid.length !== M.grid.n * M.grid.n * (M.terms + 1)) throw new Error(M.grid.file + ": wrong size");
    // The coarsest level first: every view can be drawn from it while finer tiles load.
    const C = M.levels.length - 1, [cw, ch] = M.levels[C];
    const pending = [];
    for (let ty = 0; ty * M.tile < ch; ++ty)
      for (let tx = 0; tx * M.tile < cw; ++tx) pending.push(decode(C, tx, ty).then((t) => tiles.set(key(C, tx, ty), t)));
    await Promise.all(pending);
    return Object.assign({}, M, { loaded: true, published: true });
  };

  // The basis weights and α at light l: Catmull-Rom (bicubic) between the grid's 4×4 nodes
  // around (l.x, l.y) — bilinear left 5/255 in HSH-only views beyond the sampled cone.
  function weights(l) {
    const n = M.grid.n, T = M.terms, S = T + 1;
    const gx = Math.min(n - 1, Math.max(0, (l[0] + 1) / 2 * (n - 1)));
    const gy = Math.min(n - 1, Math.max(0, (l[1] + 1) / 2 * (n - 1)));
    const i0 = Math.min(n - 2, Math.floor(gx)), j0 = Math.min(n - 2, Math.floor(gy));
    const cr = (t) => [((-t + 2) * t - 1) * t / 2, ((3 * t - 5) * t * t + 2) / 2, ((-3 * t + 4) * t + 1) * t / 2, (t - 1) * t * t / 2];
    const wx = cr(gx - i0), wy = cr(gy - j0);
    const out = new Float64Array(S);
    for (let b = 0; b < 4; ++b) {
      const j = Math.min(n - 1, Math.max(0, j0 - 1 + b));
      for (let a = 0; a < 4; ++a) {
        const f = wx[a] * wy[b];
        if (f === 0) continue;
        const i = Math.min(n - 1, Math.max(0, i0 - 1 + a)), o = (j * n + i) * S;
        for (let t = 0; t < S; ++t) out[t] += f * grid[o + t];
      }
    }
    return { w: out.subarray(0, T), alpha: out[T] };
  }

  // sRGB codes of linear values in [0, 1]: a 2^16-bucket table (within a code of the formula).
  const SRGB = new Uint8Array(65537);
  for (let i = 0; i <= 65536; ++i) {
    const v = i / 65536;
    const e = v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055;
    SRGB[i] = Math.min(255, Math.max(0, Math.floor(e * 255 + 0.5)));
  }

  api.render = async (q) => {
    const t0 = performance.now();
    const num = (k, d) => (q.has(k) ? Number(q.get(k)) : d);
    const x0 = num("x0", 0), y0 = num("y0", 0), scale = num("scale", 1), W = num("w", 1) | 0, H = num("h", 1) | 0;
    let l = (q.get("light") || M.default_light.join(",")).split(",").map(Number);
    const ln = Math.hypot(...l);
    l = l.map((v) => v / ln);
    const mode = q.get("mode") || "relit";
    const mi = M.modes.find((m) => m.name === mode);
    if (!mi) return { status: 400, text: "unknown mode '" + mode + "' (this published page has " + M.modes.map((m) => m.name).join(", ") + ")" };
    const P = {};
    for (const p of mi.params) P[p.name] = q.has(p.name) ? Number(q.get(p.name)) : p.value;
    const fi = num("intensity", 1);
    const levels = M.levels.length, coarsest = levels - 1;
    const L = Math.min(coarsest, Math.max(0, Math.floor(Math.log2(scale) + 1e-9)));
    const J = M.channels, R = M.ranges, T = M.terms, ts = M.tile, wide = M.bits === 16, top = wide ? 65535 : 255;

    // Per light: HSH_c = χ_c·(base_c + Σ_j code_j·Wq[j·3 + c]) (the ranges folded in).
    const { w, alpha } = weights(l);
    const a = mode === "lambert" || mode === "brdf" ? 1 : mode === "hsh" ? 0 : Math.min(1, Math.max(0, alpha));
    const Wq = new Float64Array(J * 3), base = new Float64Array(3);
    for (let c = 0; c < 3; ++c) {
      let m = 0;
      for (let t = 0; t < T; ++t) m += w[t] * M.mean[t * 3 + c];
      base[c] = m;
    }
    for (let j = 0; j < J; ++j) {
      const row = j * 3 * T, s = (R[j][1] - R[j][0]) / top;
      for (let c = 0; c < 3; ++c) {
        let v = 0;
        for (let t = 0; t < T; ++t) v += w[t] * M.mix[row + t * 3 + c];
        Wq[j * 3 + c] = v * s;
        base[c] += v * R[j][0];
      }
    }
    const nLo = [R[J][0], R[J + 1][0], R[J + 2][0]], nS = [0, 1, 2].map((k) => (R[J + k][1] - R[J + k][0]) / top);
    const rLo = [R[J + 3][0], R[J + 4][0], R[J + 5][0]], rS = [0, 1, 2].map((k) => (R[J + 3 + k][1] - R[J + 3 + k][0]) / top);
    const hv = [l[0], l[1], l[2] + 1], hn = Math.hypot(...hv);
    hv[0] /= hn; hv[1] /= hn; hv[2] /= hn;
    const clampD = M.display_encoded, eps = M.chroma_epsilon;
    // Cast shadows (core's LookupShadow / ShadowVisibility): the light's two neighbouring azimuths
    // of the horizon channels (after the albedo's), its elevation, the ramp.
    const A = M.azimuths || 0, lh = Math.hypot(l[0], l[1]);
    // The reflectance layer's lobes (core's AddLobe): relit, hsh, brdf and the enhancements add them.
    const S = M.lobes || 0, lobes = S > 0 && mode !== "lambert" && mode !== "normal" && mode !== "albedo";
    const kC = J + 6 + A;
    const kLo = lobes ? [0, 1, 2, 3].map((k) => R[kC + k][0]) : null;
    const kS = lobes ? [0, 1, 2, 3].map((k) => (R[kC + k][1] - R[kC + k][0]) / top) : null;
    const shadows = A > 0 && (a > 0 || lobes) && !isNaN(lh) && lh > 1e-9 * Math.abs(l[2]);
    let sA0 = 0, sA1 = 0, sT = 0, sEl = 90, sLo0 = 0, sS0 = 0, sLo1 = 0, sS1 = 0;
    const sSoft = M.shadow_softness_deg || 4;
    if (shadows) {
      let phi = Math.atan2(l[1], l[0]);
      if (phi < 0) phi += 2 * Math.PI;
      const f = (phi / (2 * Math.PI)) * A;
      sA0 = Math.floor(f) % A; sA1 = (sA0 + 1) % A; sT = f - Math.floor(f);
      sEl = (Math.atan2(l[2], lh) * 180) / Math.PI;
      sLo0 = R[J + 6 + sA0][0]; sS0 = (R[J + 6 + sA0][1] - sLo0) / top;
      sLo1 = R[J + 6 + sA1][0]; sS1 = (R[J + 6 + sA1][1] - sLo1) / top;
    }

    // The level pixel of each window column and row (nearest, the edge repeated off the image).
    const index = (v, n) => [Math.min(n - 1, Math.max(0, Math.floor(v))), v >= 0 && v < n];
    const B = 2 ** L, [LW, LH] = M.levels[L];
    const cols = new Int32Array(W), rows = new Int32Array(H), inX = new Uint8Array(W), inY = new Uint8Array(H);
    for (let i = 0; i < W; ++i) { const [v, ins] = index((x0 + (i + 0.5) * scale) / B, LW); cols[i] = v; inX[i] = ins; }
    for (let j = 0; j < H; ++j) { const [v, ins] = index((y0 + (j + 0.5) * scale) / B, LH); rows[j] = v; inY[j] = ins; }
    // The tiles in view: those not in yet are asked for, their pixels drawn from the coarsest level.
    let provisional = false;
    const tileOf = (tx, ty) => want(L, tx, ty);
    const CB = 2 ** coarsest, [CW, CH] = M.levels[coarsest];
    const out = new Uint8ClampedArray(W * H * 4);
    const W0 = new Float64Array(J), W1 = new Float64Array(J), W2 = new Float64Array(J);
    for (let k = 0; k < J; ++k) { W0[k] = Wq[k * 3]; W1[k] = Wq[k * 3 + 1]; W2[k] = Wq[k * 3 + 2]; }
    const isNormal = mode === "normal", isAlbedo = mode === "albedo", isSpecular = mode === "specular";
    const isGain = mode === "diffuse-gain", enh = isSpecular || isGain, kRel = enh ? 1 : fi;
    const needHsh = !isNormal && !isAlbedo && a < 1;
    const clamp01 = (v) => (v < 0 ? 0 : v > 1 ? 1 : v);
    const srgb = (v) => (v <= 0 ? 0 : v >= 1 ? 255 : SRGB[Math.round(v * 65536)]);
    for (let j = 0; j < H; ++j) {
      const ly = rows[j], ty = ly / ts | 0, oy = ly - ty * ts;
      let lastTx = -1, tile = null;
      for (let i = 0; i < W; ++i) {
        const lx = cols[i], tx = lx / ts | 0;
        if (tx !== lastTx) { tile = tileOf(tx, ty); lastTx = tx; }
        let t = tile, at;
        if (tile) {
          at = (oy * tile.w + (lx - tx * ts)) * 4;
        } else {
          provisional = true;
          const cx = Math.min(CW - 1, (lx * B) / CB | 0), cy = Math.min(CH - 1, (ly * B) / CB | 0);
          t = tiles.get(key(coarsest, cx / ts | 0, cy / ts | 0));
          at = ((cy % ts) * t.w + (cx % ts)) * 4;
        }
        const d = t.data, pos = t.pos;
        let n0, n1, n2, r0, r1, r2, h0 = 0, h1 = 0, h2 = 0, z0 = 0, z1 = 0, k0 = 0, k1 = 0, k2 = 0, ke = 0;
        if (wide) {
          const c16 = (ch) => d[at + pos[2 * ch]] * 256 + d[at + pos[2 * ch + 1]];
          n0 = nLo[0] + c16(J) * nS[0]; n1 = nLo[1] + c16(J + 1) * nS[1]; n2 = nLo[2] + c16(J + 2) * nS[2];
          r0 = rLo[0] + c16(J + 3) * rS[0]; r1 = rLo[1] + c16(J + 4) * rS[1]; r2 = rLo[2] + c16(J + 5) * rS[2];
          if (needHsh) {
            h0 = base[0]; h1 = base[1]; h2 = base[2];
            for (let k = 0; k < J; ++k) { const v = c16(k); h0 += v * W0[k]; h1 += v * W1[k]; h2 += v * W2[k]; }
          }
          if (shadows) { z0 = sLo0 + c16(J + 6 + sA0) * sS0; z1 = sLo1 + c16(J + 6 + sA1) * sS1; }
          if (lobes) {
            ke = kLo[3] + c16(kC + 3) * kS[3];
            ke = ke >= 0.5 ? 2 ** ke : 0;  // the tiles hold log2 of the exponent
            if (ke >= 2) { k0 = kLo[0] + c16(kC) * kS[0]; k1 = kLo[1] + c16(kC + 1) * kS[1]; k2 = kLo[2] + c16(kC + 2) * kS[2]; }
          }
        } else {
          n0 = nLo[0] + d[at + pos[J]] * nS[0]; n1 = nLo[1] + d[at + pos[J + 1]] * nS[1]; n2 = nLo[2] + d[at + pos[J + 2]] * nS[2];
          r0 = rLo[0] + d[at + pos[J + 3]] * rS[0]; r1 = rLo[1] + d[at + pos[J + 4]] * rS[1]; r2 = rLo[2] + d[at + pos[J + 5]] * rS[2];
          if (needHsh) {
            h0 = base[0]; h1 = base[1]; h2 = base[2];
            for (let k = 0; k < J; ++k) { const v = d[at + pos[k]]; h0 += v * W0[k]; h1 += v * W1[k]; h2 += v * W2[k]; }
          }
          if (shadows) { z0 = sLo0 + d[at + pos[J + 6 + sA0]] * sS0; z1 = sLo1 + d[at + pos[J + 6 + sA1]] * sS1; }
          if (lobes) {
            ke = kLo[3] + d[at + pos[kC + 3]] * kS[3];
            ke = ke >= 0.5 ? 2 ** ke : 0;
            if (ke >= 2) { k0 = kLo[0] + d[at + pos[kC]] * kS[0]; k1 = kLo[1] + d[at + pos[kC + 1]] * kS[1]; k2 = kLo[2] + d[at + pos[kC + 2]] * kS[2]; }
          }
        }
        let o0, o1, o2;
        if (isNormal) {
          o0 = n0; o1 = n1; o2 = n2;
        } else if (isAlbedo) {
          o0 = r0; o1 = r1; o2 = r2;
        } else {
          if (needHsh && M.compact) {  // χ from the albedo, as core's ChromaFactors
            const p0 = r0 > 0 ? r0 : 0, p1 = r1 > 0 ? r1 : 0, p2 = r2 > 0 ? r2 : 0;
            const inv = 1 / (Math.sqrt((p0 * p0 + p1 * p1 + p2 * p2) / 3) + eps);
            h0 *= (p0 + eps) * inv; h1 *= (p1 + eps) * inv; h2 *= (p2 + eps) * inv;
          }
          const ndlRaw = n0 * l[0] + n1 * l[1] + n2 * l[2];
          let ndl = ndlRaw > 0 ? ndlRaw : 0, vis = 1;
          if (shadows) {
            const v = (sEl - ((1 - sT) * z0 + sT * z1)) / sSoft + 0.5;
            vis = v <= 0 ? 0 : v >= 1 ? 1 : v;
          }
          ndl *= a > 0 ? vis : 1;
          o0 = kRel * ((1 - a) * h0 + a * r0 * ndl);
          o1 = kRel * ((1 - a) * h1 + a * r1 * ndl);
          o2 = kRel * ((1 - a) * h2 + a * r2 * ndl);
          if (lobes && ke >= 2 && ke <= 4096 && ndlRaw > 0) {  // (e + 8)/8 · max(0, n·h)^e · n·l · V, n as stored
            const nn = Math.hypot(n0, n1, n2) || 1, ndh = (n0 * hv[0] + n1 * hv[1] + n2 * hv[2]) / nn;
            if (ndh > 0) {
              const s = kRel * vis * ((ke + 8) / 8) * Math.pow(ndh, ke) * (ndlRaw / nn);
              o0 += k0 * s; o1 += k1 * s; o2 += k2 * s;
            }
          }
          if (clampD) { o0 = clamp01(o0); o1 = clamp01(o1); o2 = clamp01(o2); }
          if (isSpecular) {
            const ndh = Math.max(0, n0 * hv[0] + n1 * hv[1] + n2 * hv[2]);
            const spec = ndlRaw > 0 ? P.ks * Math.pow(ndh, P.exp) : 0;
            o0 = P.kd * o0 + spec; o1 = P.kd * o1 + spec; o2 = P.kd * o2 + spec;
          } else if (isGain) {
            o0 = Math.max(0, r0 + P.gain * (o0 - r0)); o1 = Math.max(0, r1 + P.gain * (o1 - r1)); o2 = Math.max(0, r2 + P.gain * (o2 - r2));
          }
          if (enh) {
            o0 *= fi; o1 *= fi; o2 *= fi;
            if (clampD) { o0 = clamp01(o0); o1 = clamp01(o1); o2 = clamp01(o2); }
          }
        }
        const o = (j * W + i) * 4;
        if (isNormal) {
          out[o] = Math.floor(clamp01(0.5 * (o0 + 1)) * 255 + 0.5);
          out[o + 1] = Math.floor(clamp01(0.5 * (o1 + 1)) * 255 + 0.5);
          out[o + 2] = Math.floor(clamp01(0.5 * (o2 + 1)) * 255 + 0.5);
        } else if (clampD) {
          out[o] = Math.floor(clamp01(o0) * 255 + 0.5); out[o + 1] = Math.floor(clamp01(o1) * 255 + 0.5); out[o + 2] = Math.floor(clamp01(o2) * 255 + 0.5);
        } else {
          out[o] = srgb(o0); out[o + 1] = srgb(o1); out[o + 2] = srgb(o2);
        }
        out[o + 3] = inX[i] && inY[j] ? 255 : 0;
      }
    }
    return { status: 200, bytes: out, level: provisional ? coarsest : L, provisional, ms: performance.now() - t0 };
  };

  return api;
})();
