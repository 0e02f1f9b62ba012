#!/usr/bin/env bash
# Issue 16's GPU figures beside the CPU rasterizer's, measured in one run on one machine:
# for every graphics adapter this machine has (`docksim adapters`: a GPU on Vulkan and GL,
# Mesa's llvmpipe, lavapipe), the render bench's bare clear + readback and camera frame
# (criterion medians, and their ratio) and a randomized z-motion batch's runs/min, with
# whether its summary.json is the same byte for byte as the first adapter's.
#
#   bash sim/benches/gpu-compare.sh [RUNS [JOBS]]      (defaults: 48 runs, one job per core)
#
# It builds docksim and the render bench with cargo, unless DOCKSIM and RENDER_BENCH name
# binaries built elsewhere (for a machine with no cargo or no crates.io: build here, strip,
# copy both; run it from a checkout's root, the bench reads scenes/z-motion.json there).
# It writes only inside a new temporary folder, removed at the end, and prints a Markdown
# table on standard output (progress on standard error).
set -euo pipefail
runs=${1:-48}
jobs=${2:-$(nproc)}
cd "$(dirname "$0")/../.."
if [ -z "${DOCKSIM:-}" ] || [ -z "${RENDER_BENCH:-}" ]; then
  cargo build --release -p sim --bin docksim >&2
  cargo bench -p sim --bench render --no-run >&2
  DOCKSIM=${DOCKSIM:-target/release/docksim}
  RENDER_BENCH=${RENDER_BENCH:-$(ls -t target/release/deps/render-* | grep -v '\.d$' | head -n 1)}
fi
for b in "$DOCKSIM" "$RENDER_BENCH"; do
  [ -x "$b" ] || { echo "gpu-compare: $b is not an executable" >&2; exit 1; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# The adapters, one "backend<TAB>name" line each (the text listing: no JSON tool needed).
"$DOCKSIM" adapters >&2 || { echo "gpu-compare: no adapter to measure" >&2; exit 1; }
"$DOCKSIM" adapters | sed -n 's/^  [0-9]*: \(.*\) (\([A-Za-z0-9]*\), \([A-Za-z]*\)[;)].*/\2\t\3\t\1/p' > "$tmp/adapters.tsv"
[ -s "$tmp/adapters.tsv" ] || { echo "gpu-compare: could not read the adapters from \`docksim adapters\`" >&2; exit 1; }

# The median of a criterion bench's "time: [lo median hi]" line, in ms.
median_ms() {
  awk -v want="$1" '
    index($0, want) == 1 { found = 1 }
    found && /time:/ {
      for (i = 1; i <= NF; i++) if ($i ~ /^\[/) { v = $(i + 2); u = $(i + 3); break }
      if (u == "µs" || u == "us") v /= 1000; else if (u == "s") v *= 1000; else if (u == "ns") v /= 1e6
      printf "%.2f", v; exit
    }' "$2"
}

echo "| adapter | backend | type | bare clear + readback, ms | camera frame, ms | ratio | batch, runs/min (--jobs $jobs, $runs runs) | summary.json as the first row's |"
echo "|---|---|---|---|---|---|---|---|"
k=0
first=""
while IFS=$'\t' read -r backend kind name; do
  k=$((k + 1))
  env=(WGPU_BACKEND="$(echo "$backend" | tr 'A-Z' 'a-z')" WGPU_ADAPTER_NAME="$name")
  echo "gpu-compare: $name ($backend, $kind): render bench" >&2
  env "${env[@]}" "$RENDER_BENCH" --bench 'render/clear_readback_1280x1024_noaa$|testbed/camera_frame_1280x1024$' \
    > "$tmp/bench$k.txt" 2>&1 || { echo "gpu-compare: the bench failed on $name:" >&2; tail -n 5 "$tmp/bench$k.txt" >&2; continue; }
  clear=$(median_ms render/clear_readback_1280x1024_noaa "$tmp/bench$k.txt")
  frame=$(median_ms testbed/camera_frame_1280x1024 "$tmp/bench$k.txt")
  ratio=$(awk -v a="$frame" -v b="$clear" 'BEGIN { if (b > 0) printf "%.2f", a / b; else print "-" }')
  echo "gpu-compare: $name ($backend, $kind): batch" >&2
  env "${env[@]}" "$DOCKSIM" batch scenes/z-motion.json --runs "$runs" --seed 1 --jobs "$jobs" \
    --out "$tmp/batch$k" > "$tmp/batch$k.txt" 2>&1 || { echo "gpu-compare: the batch failed on $name" >&2; tail -n 5 "$tmp/batch$k.txt" >&2; continue; }
  rpm=$(grep -o '[0-9.]* runs/min' "$tmp/batch$k.txt" | tail -n 1 | cut -d' ' -f1)
  if [ -z "$first" ]; then
    first="$tmp/batch$k/summary.json"
    same="(first)"
  elif cmp -s "$first" "$tmp/batch$k/summary.json"; then
    same="yes"
  else
    same="no"
  fi
  echo "| $name | $backend | $kind | $clear | $frame | $ratio | $rpm | $same |"
done < "$tmp/adapters.tsv"
