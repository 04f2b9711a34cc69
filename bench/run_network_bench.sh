#!/usr/bin/env bash
# The feature extractor (KPFCNN) and one training step of gfm, side by side with the same network
# in PyTorch (bench/torch_kpfcnn.py), in one run.
#
#   bench/run_network_bench.sh                    # ROUNDS=3, the three width sets below, CONFIGS below
#   ROUNDS=5 REPS=7 CONFIGS=2 WIDTHS="32,64,128,256,512" bench/run_network_bench.sh
#
# 1. builds bench_network in build-bench (-DGFM_BUILD_BENCH=ON; only that target), sets up
#    bench/.venv with torch (setup_venv.sh --torch);
# 2. per width set: exports the inputs of the pair tr_reg_080 + tr_reg_081 (FAUST_r, neighbour limits
#    calibrated at 0.8 on the uncropped pyramids of CALIB), computes gfm's double-precision output
#    and weight gradient on them (bench_network double) and cross-checks them against float64
#    autograd (torch_kpfcnn.py check);
# 3. runs ROUNDS rounds; each round measures the GEMM rate (bench_network gemm), then for every
#    width set and thread configuration gfm (bench_network time) and torch (torch_kpfcnn.py time),
#    one after the other, the order alternating per round, each in a fresh process, REPS timed runs
#    each (median);
# 4. runs the per-layer breakdown of gfm once per width set and configuration (bench_network breakdown);
# 5. prints the tables (also bench/out/network-summary.md); raw runs in bench/out/network/results-*.jsonl.
# Environment: ROUNDS (3), REPS (5), WIDTHS (space-separated width sets), CONFIGS (space-separated
# THREADS[:OMP_WAIT_POLICY], default "2 2:PASSIVE 1": both sides get the same threads and the same
# libgomp wait policy; unset = the default, which spins), CALIB (FAUST_r stems for the neighbour
# limits), BUILD (build folder), DATA (the shared data folder).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
build="${BUILD:-$root/build-bench}"
data="${DATA:-$root/../shared/data}"
out="$here/out"
nout="$out/network"
rounds="${ROUNDS:-3}"
reps="${REPS:-5}"
read -r -a configs <<<"${CONFIGS:-2 2:PASSIVE 1}"
read -r -a width_sets <<<"${WIDTHS:-32,64,128,256,512 64,128,256,512,1024 128,256,512,1024,2048}"
read -r -a calib_stems <<<"${CALIB:-tr_reg_000 tr_reg_010 tr_reg_020 tr_reg_030 tr_reg_040 tr_reg_050 tr_reg_060 tr_reg_070}"
faust_r="$data/FAUST_r/off"
src="$faust_r/tr_reg_080.off" tgt="$faust_r/tr_reg_081.off"
calib=""
for s in "${calib_stems[@]}"; do calib+="${calib:+,}$faust_r/$s.off"; done
mkdir -p "$nout"

echo "== build ($build)" >&2
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build" -G Ninja -DGFM_BUILD_BENCH=ON -DGFM_BUILD_TESTS=OFF >/dev/null
fi
cmake --build "$build" --target bench_network -j2 >/dev/null
bash "$here/setup_venv.sh" --torch
py="$here/.venv/bin/python"
peer="$here/torch_kpfcnn.py"
bn="$build/bench/bench_network"
common=(--cache "$out/cache" --calib "$calib")
dir_of() { echo "$nout/w${1//,/-}"; }

echo "== export and cross-check" >&2
checks=()
for w in "${width_sets[@]}"; do
  d="$(dir_of "$w")"
  "$bn" export "$src" "$tgt" --widths "$w" --out "$d" "${common[@]}" >&2
  "$bn" double "$d" >&2
  "$py" "$peer" check "$d" >"$d/check.json"
  checks+=(--check "$d/check.json")
done

results="$nout/results-$(date +%Y%m%d-%H%M%S).jsonl"
echo "== $rounds rounds -> $results (load: $(cut -d' ' -f1-3 /proc/loadavg))" >&2
# with_config THREADS[:POLICY] CMD...: runs CMD with OMP_WAIT_POLICY set (or unset) and --threads.
with_config() {
  local t="${1%%:*}" pol=""
  [[ "$1" == *:* ]] && pol="${1#*:}"
  shift
  if [[ -n "$pol" ]]; then OMP_WAIT_POLICY="$pol" "$@" --threads "$t"; else env -u OMP_WAIT_POLICY "$@" --threads "$t"; fi
}
gfm_time() { with_config "$2" "$bn" time "$src" "$tgt" --widths "$1" --reps "$reps" "${common[@]}"; }
torch_time() { with_config "$2" "$py" "$peer" time "$(dir_of "$1")" --reps "$reps"; }
for ((r = 1; r <= rounds; ++r)); do
  echo "-- round $r/$rounds (load: $(cut -d' ' -f1-3 /proc/loadavg))" >&2
  "$bn" gemm --reps 5 --threads 2 >>"$results"
  for c in "${configs[@]}"; do
    for w in "${width_sets[@]}"; do
      if ((r % 2)); then gfm_time "$w" "$c"; torch_time "$w" "$c"; else torch_time "$w" "$c"; gfm_time "$w" "$c"; fi >>"$results"
    done
  done
done

echo "== per-layer breakdown (load: $(cut -d' ' -f1-3 /proc/loadavg))" >&2
breakdowns=()
for c in "${configs[@]}"; do
  for w in "${width_sets[@]}"; do
    d="$(dir_of "$w")"
    tag="${c/:/-}"
    with_config "$c" "$bn" breakdown "$src" "$tgt" --widths "$w" --reps "$reps" "${common[@]}" \
      --md "$d/breakdown-$tag.md" >"$d/breakdown-$tag.json"
    breakdowns+=(--breakdown "$d/breakdown-$tag.json")
  done
done

{
  echo "gfm feature extractor vs PyTorch, $(date -u +%Y-%m-%d), $(nproc) cores, $(. /etc/os-release && echo "$PRETTY_NAME"), $rounds rounds of $reps runs, configurations (threads[:OMP_WAIT_POLICY]) ${configs[*]}, load at the end $(cut -d' ' -f1-3 /proc/loadavg)"
  echo
  "$py" "$peer" summary "$results" "${checks[@]}" "${breakdowns[@]}"
} | tee "$out/network-summary.md"
