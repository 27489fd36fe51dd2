// SPDX-License-Identifier: MIT
// The rules of IIIF Presentation API 3.0 and Image API 3.0 that a published manifest and its
// level-0 image services must follow, as checks (no JSON schema is installable here: the rules
// are taken from the specifications' MUSTs, section by section; docs/viewer.md lists them).
// Each function returns the problems found, one line each ("" none).
"use strict";

const PRESENTATION = "http://iiif.io/api/presentation/3/context.json";
const IMAGE = "http://iiif.io/api/image/3/context.json";
const isUri = (s) => typeof s === "string" && /^https?:\/\/[^\s#]+$/.test(s);
const posInt = (v) => Number.isInteger(v) && v > 0;
// A language map: { "en": ["…"], "none": ["…"] } (Presentation 3, §4.3 "Language of Property Values").
function langMap(v) {
  return v && typeof v === "object" && !Array.isArray(v) && Object.keys(v).length > 0 &&
    Object.entries(v).every(([k, a]) => /^([a-z]{2,3}(-[A-Za-z0-9]+)*|none)$/.test(k) && Array.isArray(a) && a.every((s) => typeof s === "string"));
}
function contextLast(ctx, want) { return ctx === want || (Array.isArray(ctx) && ctx[ctx.length - 1] === want); }

function checkManifest(m, where) {
  const p = [];
  const need = (cond, what) => { if (!cond) p.push(where + ": " + what); };
  const ids = new Map();
  const uniqueId = (o, kind) => {
    need(isUri(o.id), kind + " id " + JSON.stringify(o.id) + " is not an http(s) URI without a fragment");
    need(!ids.has(o.id), kind + " id " + o.id + " is not unique");
    ids.set(o.id, kind);
  };
  need(contextLast(m["@context"], PRESENTATION), "@context is not (or does not end with) " + PRESENTATION);
  need(m.type === "Manifest", "type is not Manifest");
  uniqueId(m, "Manifest");
  need(langMap(m.label), "label is not a language map");
  if (m.summary !== undefined) need(langMap(m.summary), "summary is not a language map");
  if (m.metadata !== undefined)
    need(Array.isArray(m.metadata) && m.metadata.every((e) => langMap(e.label) && langMap(e.value)), "metadata entries need label and value language maps");
  for (const key of ["thumbnail", "rendering", "seeAlso"]) {
    if (m[key] === undefined) continue;
    need(Array.isArray(m[key]) && m[key].every((r) => isUri(r.id) && typeof r.type === "string"), key + ": each resource needs an id and a type");
  }
  if (m.rendering) need(m.rendering.every((r) => langMap(r.label) && typeof r.format === "string"), "rendering: each needs a label and a format");
  need(Array.isArray(m.items) && m.items.length > 0, "items must list at least one Canvas");
  for (const c of m.items || []) {
    need(c.type === "Canvas", "an item is not a Canvas");
    uniqueId(c, "Canvas");
    need(posInt(c.width) && posInt(c.height), "Canvas " + c.id + ": width and height must be positive integers, together");
    need(Array.isArray(c.items) && c.items.length > 0, "Canvas " + c.id + ": items must hold an AnnotationPage");
    for (const pg of c.items || []) {
      need(pg.type === "AnnotationPage", "Canvas " + c.id + ": an item is not an AnnotationPage");
      uniqueId(pg, "AnnotationPage");
      for (const a of pg.items || []) {
        need(a.type === "Annotation" && a.motivation === "painting", "a painting annotation needs type Annotation and motivation painting");
        uniqueId(a, "Annotation");
        need(a.target === c.id || (typeof a.target === "string" && a.target.startsWith(c.id + "#")), "a painting annotation must target its Canvas");
        const bodies = a.body && a.body.type === "Choice" ? a.body.items : [a.body];
        need(Array.isArray(bodies) && bodies.length > 0, "the painting annotation has no body");
        for (const b of bodies || []) {
          need(b && isUri(b.id) && b.type === "Image" && /^image\//.test(b.format || ""), "an image body needs an id, type Image and an image/ format");
          if (b && (b.width !== undefined || b.height !== undefined)) need(posInt(b.width) && posInt(b.height), "an image's width and height come together");
          for (const s of (b && b.service) || []) {
            need(isUri(s.id || s["@id"]) && (s.type || s["@type"]), "a service needs an id and a type");
            if (s.type === "ImageService3") need(["level0", "level1", "level2"].includes(s.profile), "an ImageService3 needs a level profile");
          }
        }
      }
    }
    for (const pg of c.annotations || []) {
      need(pg.type === "AnnotationPage", "Canvas " + c.id + ": annotations must be AnnotationPages");
      uniqueId(pg, "AnnotationPage");
      for (const a of pg.items || []) {
        need(a.type === "Annotation", "a canvas annotation is not an Annotation");
        uniqueId(a, "Annotation");
        need(a.motivation !== "painting", "a non-painting page holds a painting annotation");
        const t = a.target;
        need(t && (t === c.id || t.source === c.id || (typeof t === "string" && t.startsWith(c.id + "#"))), "annotation " + a.id + " does not target its Canvas");
        if (a.body) need(a.body.type === "TextualBody" && typeof a.body.value === "string", "annotation " + a.id + ": a body is a TextualBody with a value");
        need(Object.keys(a).every((k) => !k.startsWith("screenlit:")), "annotation " + a.id + ": a property outside the IIIF context");
      }
    }
  }
  return p;
}

// The JPEG's size from its SOFn marker.
function jpegSize(buf) {
  if (buf[0] !== 0xff || buf[1] !== 0xd8) return null;
  for (let i = 2; i + 9 < buf.length;) {
    if (buf[i] !== 0xff) return null;
    const marker = buf[i + 1], len = buf.readUInt16BE(i + 2);
    if (marker >= 0xc0 && marker <= 0xcf && ![0xc4, 0xc8, 0xcc].includes(marker)) return { h: buf.readUInt16BE(i + 5), w: buf.readUInt16BE(i + 7) };
    i += 2 + len;
  }
  return null;
}

// An image service's info.json (Image API 3.0 §5) and what level 0 promises (compliance §3:
// "a service whose Image Information response includes the tiles property must support requests
// for the sizes implicit in the width, height and scaleFactors values given for tiles", and the
// listed sizes): every such request is made in canonical form (§4.7: region "full" for the whole
// image, else x,y,w,h; size w,h; "max") and its JPEG's size checked. get(url) → {status, body}.
async function checkImageService(info, id, get) {
  const p = [];
  const need = (cond, what) => { if (!cond) p.push(id + "/info.json: " + what); };
  need(contextLast(info["@context"], IMAGE), "@context is not " + IMAGE);
  need(info.id === id && isUri(info.id), "id is not the service's base URI");
  need(info.type === "ImageService3", "type is not ImageService3");
  need(info.protocol === "http://iiif.io/api/image", "protocol is not http://iiif.io/api/image");
  need(["level0", "level1", "level2"].includes(info.profile), "profile is not a compliance level");
  need(posInt(info.width) && posInt(info.height), "width and height must be positive integers");
  if (info.maxHeight !== undefined) need(posInt(info.maxWidth), "maxHeight without maxWidth");
  // §5.3: maxHeight defaults to maxWidth; "max" is the largest size within them (here: the largest listed).
  const maxW = info.maxWidth || info.width, maxH = info.maxHeight || info.maxWidth || info.height;
  const requests = [];
  for (const s of info.sizes || []) {
    need(posInt(s.width) && posInt(s.height) && s.width <= maxW && s.height <= maxH, "a size is not positive or exceeds the maximum");
    requests.push(["full/" + s.width + "," + s.height, s.width, s.height]);
  }
  const largest = (info.sizes || []).reduce((a, s) => (s.width > a.width ? s : a), { width: 0, height: 0 });
  if (info.maxWidth) need(largest.width > 0, "maxWidth without the sizes it allows");
  requests.push(["full/max", info.maxWidth ? largest.width : info.width, info.maxWidth ? largest.height : info.height]);
  let tiles = 0;
  for (const t of info.tiles || []) {
    need(posInt(t.width) && (t.height === undefined || posInt(t.height)) && Array.isArray(t.scaleFactors) && t.scaleFactors.every(posInt),
      "a tile set needs a width and positive scale factors");
    const tw = t.width, th = t.height || t.width;
    for (const sf of t.scaleFactors || []) {
      for (let y = 0; y < info.height; y += th * sf)
        for (let x = 0; x < info.width; x += tw * sf) {
          const rw = Math.min(tw * sf, info.width - x), rh = Math.min(th * sf, info.height - y);
          const sw = Math.ceil(rw / sf), sh = Math.ceil(rh / sf);
          const region = rw === info.width && rh === info.height ? "full" : x + "," + y + "," + rw + "," + rh;
          requests.push([region + "/" + sw + "," + sh, sw, sh]);
          tiles++;
        }
    }
  }
  for (const [path, w, h] of requests) {
    const r = await get(id + "/" + path + "/0/default.jpg");
    const size = r.status === 200 ? jpegSize(r.body) : null;
    if (!size || size.w !== w || size.h !== h)
      p.push(id + "/" + path + "/0/default.jpg: " + (r.status !== 200 ? "HTTP " + r.status : size ? size.w + "x" + size.h + ", not " + w + "x" + h : "not a JPEG"));
  }
  return { problems: p, tiles: requests.length };
}

module.exports = { checkManifest, checkImageService, jpegSize };
