#!/usr/bin/env bash
# Looks at the study's report page as a person would: renders
# handling-report/index.html in headless Chromium (Debian's `chromium`,
# not needed by `cargo test`) to a PNG, and fails if the page did not
# render (an empty or missing screenshot). Usage: tests/browser/report.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/../.."
out="${1:-target/report-screenshot.png}"
browser="$(command -v chromium || command -v chromium-browser || true)"
if [ -z "$browser" ]; then
    echo "report.sh: no chromium on PATH (apt-get install chromium)" >&2
    exit 2
fi
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
cargo run -q --release -- --out "$dir/report" > /dev/null
"$browser" --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
    --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$dir/profile" --window-size=1200,4000 \
    --screenshot="$out" "file://$dir/report/index.html" 2> "$dir/chromium.log" || {
    cat "$dir/chromium.log" >&2
    exit 1
}
size=$(stat -c %s "$out" 2>/dev/null || echo 0)
if [ "$size" -lt 20000 ]; then
    echo "report.sh: the screenshot is $size bytes: the page did not render" >&2
    exit 1
fi
echo "rendered handling-report/index.html to $out ($size bytes)"
