#!/usr/bin/env bash
# Training throughput of gfm-train binaries side by side (for example this tree's and an
# older commit's): each runs STEPS steps on the same dataset and options, in interleaved
# rounds, and the steps per second after the first 20 steps are read from its log.jsonl
# (STEPS > 20).
#
#   bench/train_throughput.sh DATASET STEPS LABEL=GFM_TRAIN [LABEL=GFM_TRAIN ...] [-- gfm-train options]
#
# Example (augmented training, this tree against commit 838b022 built in /tmp/old):
#   bench/train_throughput.sh FAUST_r 300 new=build/gfm-train old=/tmp/old/build/gfm-train \
#     -- --scale-jitter 0.1 --noise 0.005
set -euo pipefail
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
DATASET=${1:?usage: bench/train_throughput.sh DATASET STEPS LABEL=BIN... [-- options]}
STEPS=${2:?steps}
[ "$STEPS" -gt 20 ] || { echo "STEPS must be more than 20" >&2; exit 2; }
shift 2
bins=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do bins+=("$1"); shift; done
[ $# -gt 0 ] && shift
ROUNDS=${ROUNDS:-2}
if [ -z "${OUT:-}" ]; then
  OUT=$(mktemp -d)
  trap 'rm -rf "$OUT"' EXIT
fi
CACHE=${GFM_CACHE_DIR:-$OUT/cache}
# One untimed step fills the basis cache that all the binaries then read.
first=${bins[0]}
"${first#*=}" --dataset "$DATASET" --output "$OUT/warm" --cache-dir "$CACHE" --val-pairs 0 --stop-after 1 -q "$@"
rm -rf "$OUT/warm"
for r in $(seq "$ROUNDS"); do
  for b in "${bins[@]}"; do
    label=${b%%=*}
    run="$OUT/$label-$r"
    "${b#*=}" --dataset "$DATASET" --output "$run" --cache-dir "$CACHE" --val-pairs 0 --stop-after "$STEPS" -q "$@"
    python3 - "$label" "$r" "$run/log.jsonl" <<'EOF'
import json, sys
label, r, path = sys.argv[1:]
rows = [json.loads(l) for l in open(path) if '"loss"' in l]
a, b = rows[19], rows[-1]
print(f"{label:>10} round {r}: {(b['step'] - a['step']) / (b['seconds'] - a['seconds']):.2f} steps/s "
      f"(steps {a['step']}-{b['step']})")
EOF
    rm -rf "$run"
  done
done
