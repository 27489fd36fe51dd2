#!/usr/bin/env bash
# ctest wrapper for the browser tests: needs Debian's chromium and Node (with npm, to fetch
# puppeteer-core once into the build tree). Exit 77 = skipped, with the reason; under
# SCREENLIT_STRICT (CI) a skip is a failure (exit 1).
#   usage: run.sh TEST.cjs SCREENLIT_EXE CONFIG WORKDIR [MORE...]
#   (the test gets SCREENLIT_EXE CONFIG WORKDIR CHROMIUM MORE...)
set -uo pipefail
TEST=$1 SL=$2 CONFIG=$3 WORK=$4
shift 4
HERE=$(cd "$(dirname "$0")" && pwd)
skip() {
  if [ -n "${SCREENLIT_STRICT:-}" ]; then echo "FAIL (SCREENLIT_STRICT: a skip is a failure): $1"; exit 1; fi
  echo "SKIP: $1"; exit 77
}
CHROMIUM=${SCREENLIT_CHROMIUM:-/usr/bin/chromium}
[ -x "$CHROMIUM" ] || skip "$CHROMIUM not installed (apt-get install chromium)"
command -v node >/dev/null || skip "node not installed"
mkdir -p "$WORK"
# One npm install at a time (the capture and view tests share the folder).
exec 9>"$WORK/.npm.lock"
flock 9
if [ ! -d "$WORK/node_modules/puppeteer-core" ]; then
  cp "$HERE/package.json" "$WORK/"
  (cd "$WORK" && npm install --no-audit --no-fund --loglevel=error) ||
    skip "npm could not install puppeteer-core"
fi
# A IIIF viewer to open the published manifest in (web.annotate): Mirador's self-contained
# bundle, from its npm tarball alone (no dependencies: mirador.min.js holds them).
if [ ! -f "$WORK/mirador/package/dist/mirador.min.js" ]; then
  mkdir -p "$WORK/mirador"
  (cd "$WORK/mirador" && npm pack --silent mirador@3.4.3 >/dev/null && tar xzf mirador-3.4.3.tgz) ||
    skip "npm could not fetch mirador 3.4.3"
fi
flock -u 9
NODE_PATH="$WORK/node_modules" exec node "$HERE/$TEST" "$SL" "$CONFIG" "$WORK" "$CHROMIUM" "$@"
