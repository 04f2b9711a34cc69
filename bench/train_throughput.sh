#!/usr/bin/env bash
# Training throughput of gfm-train commands side by side (for example this tree's and an
# older commit's, or one process against several MPI ranks): each runs STEPS steps on the same
# dataset and options, in interleaved rounds, and the steps per second after the first 20
# steps are read from its log.jsonl (STEPS > 20), with the median time of each phase of a step
# (log.jsonl "phase_seconds"). A command is split at spaces, so it may
# carry a launcher and options of its own. The load average is printed before and after, and
# at the end each command's rate against the first command's, round by round, with their
# median and the ratio of the mean rates.
#
#   bench/train_throughput.sh DATASET STEPS LABEL=COMMAND [LABEL=COMMAND ...] [-- gfm-train options]
#
# Example (augmented training, this tree against commit 838b022 built in /tmp/old):
#   bench/train_throughput.sh FAUST_r 300 new=build/gfm-train old=/tmp/old/build/gfm-train \
#     -- --scale-jitter 0.1 --noise 0.005
# Example (one process with 1 and 2 threads against 2 MPI ranks of 1 thread):
#   bench/train_throughput.sh FAUST_r 120 "t1=build/gfm-train --threads 1" "t2=build/gfm-train --threads 2" \
#     "r2=mpirun --oversubscribe -np 2 build/gfm-train --threads 1"
set -euo pipefail
# mpirun refuses root without these (README, "Threads and several processes (MPI)").
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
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
mkdir -p "$OUT"
: >"$OUT/rates.txt"
CACHE=${GFM_CACHE_DIR:-$OUT/cache}
# One untimed step fills the basis cache that all the binaries then read.
read -r -a first <<<"${bins[0]#*=}"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
"${first[@]}" --dataset "$DATASET" --output "$OUT/warm" --cache-dir "$CACHE" --val-pairs 0 --stop-after 1 -q "$@"
rm -rf "$OUT/warm"
for r in $(seq "$ROUNDS"); do
  for b in "${bins[@]}"; do
    label=${b%%=*}
    run="$OUT/$label-$r"
    read -r -a cmd <<<"${b#*=}"
    "${cmd[@]}" --dataset "$DATASET" --output "$run" --cache-dir "$CACHE" --val-pairs 0 --stop-after "$STEPS" -q "$@"
    python3 - "$label" "$r" "$run/log.jsonl" "$OUT/rates.txt" <<'EOF'
import json, sys
label, r, path = sys.argv[1:4]
rows = [json.loads(l) for l in open(path) if '"loss"' in l]
a, b = rows[19], rows[-1]
rate = (b['step'] - a['step']) / (b['seconds'] - a['seconds'])
line = f"{label:>10} round {r}: {rate:.2f} steps/s (steps {a['step']}-{b['step']})"
with open(sys.argv[4], 'a') as rates:  # for the summary over the rounds
    rates.write(f"{label} {r} {rate}\n")
timed = [x for x in rows[20:] if 'allreduce_seconds' in x]
if timed:  # several ranks: the all-reduces of a step (waits for the slowest rank included)
    n = len(timed)
    sec = sorted(x['allreduce_seconds'] for x in timed)
    line += (f"; all-reduce per step: {sum(x['allreduce_calls'] for x in timed) / n:.0f} calls, "
             f"{sum(x['allreduce_bytes'] for x in timed) / n / 1e6:.3f} MB, "
             f"median {1e3 * sec[n // 2]:.1f} ms, mean {1e3 * sum(sec) / n:.1f} ms")
print(line)
phased = [x for x in rows[20:] if 'phase_seconds' in x]
if phased:  # where a step's time goes (median of each phase, ms; rank 0's view)
    def median(v):
        v = sorted(v)
        return v[len(v) // 2]
    names = ['augment', 'ground_truth', 'forward', 'coefficients', 'pairs', 'backward', 'gradient_sum',
             'optimizer']  # in the order they run
    print(' ' * 12 + 'phases (median ms): ' +
          ', '.join(f"{k} {1e3 * median([x['phase_seconds'][k] for x in phased]):.1f}" for k in names))
busy = [x['rank_busy_seconds'] for x in rows[20:] if 'rank_busy_seconds' in x]
if busy:  # several ranks: each rank's own work in a step, waits excluded (mean ms), and its spread
    n = len(busy)
    per_rank = [1e3 * sum(b[r] for b in busy) / n for r in range(len(busy[0]))]
    spread = 1e3 * sum(max(b) - min(b) for b in busy) / n
    print(' ' * 12 + 'own work per step (mean ms): ' + ' / '.join(f"rank {r} {v:.1f}" for r, v in enumerate(per_rank)) +
          f"; slowest minus fastest rank {spread:.1f}")
EOF
    rm -rf "$run"
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
# Each command against the first, round by round: on a host whose speed swings between runs a
# minute apart, the ratio within a round (the runs next to each other) is the steadier figure.
python3 - "$OUT/rates.txt" <<'EOF'
import sys
rates = {}
for line in open(sys.argv[1]):
    label, r, rate = line.split()
    rates.setdefault(label, {})[int(r)] = float(rate)
labels = list(rates)
base = labels[0]
for label in labels[1:]:
    ratios = [rates[label][r] / rates[base][r] for r in sorted(rates[base]) if r in rates[label]]
    s, n = sorted(ratios), len(ratios)
    median = (s[(n - 1) // 2] + s[n // 2]) / 2
    mean = lambda v: sum(v) / len(v)
    of_means = mean(list(rates[label].values())) / mean(list(rates[base].values()))
    print(f"{label:>10} / {base}: " + ' / '.join(f"{x:.2f}" for x in ratios) +
          f" by round; median {median:.2f}; ratio of the mean rates {of_means:.2f}")
EOF
