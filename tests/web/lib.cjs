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
module.exports = { failures, check, sleep, waitFor, stop, base, tokenOf, get };
