#!/usr/bin/env bash
# ctest wrapper for the web capture test: needs Debian's chromium and Node (with npm, to
# fetch puppeteer-core once into the build tree). Exit 77 = skipped, with the reason.
#   usage: run.sh SCREENLIT_EXE CONFIG WORKDIR
set -uo pipefail
SL=$1 CONFIG=$2 WORK=$3
HERE=$(cd "$(dirname "$0")" && pwd)
CHROMIUM=${SCREENLIT_CHROMIUM:-/usr/bin/chromium}
[ -x "$CHROMIUM" ] || { echo "SKIP: $CHROMIUM not installed (apt-get install chromium)"; exit 77; }
command -v node >/dev/null || { echo "SKIP: node not installed"; exit 77; }
mkdir -p "$WORK"
if [ ! -d "$WORK/node_modules/puppeteer-core" ]; then
  cp "$HERE/package.json" "$WORK/"
  (cd "$WORK" && npm install --no-audit --no-fund --loglevel=error) ||
    { echo "SKIP: npm could not install puppeteer-core"; exit 77; }
fi
NODE_PATH="$WORK/node_modules" exec node "$HERE/capture_test.cjs" "$SL" "$CONFIG" "$WORK" "$CHROMIUM"
