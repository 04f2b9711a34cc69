#!/usr/bin/env python3
"""A model of data-parallel training over N nodes, fitted to two measured step rates.

Inputs are what bench/train_throughput.sh prints for one process of one thread ("t1") and two
ranks of one thread ("r2"), the all-reduce volume, count and time per step of the two-rank run,
and the weight count from gfm-train's log. The step time of R ranks is modelled as

    T(R) = P / R + S + A(R)

P: the work that splits over the ranks (the network's forward and backward of the batch's shapes),
S: what the fit leaves on every rank (the optimizer step on every weight, every pair's k-by-k
solve, imbalance between the ranks), A(R): the all-reduces. T(1) = P + S and T(2) = P / 2 + S + A2
(A2 measured, waits included) give P and S.

A step's all-reduces (gfm-train, src/nn/trainer.cpp and include/gfm/nn/geomfmaps.h):
- the gradient, 4 bytes per weight;
- the batch's spectral coefficients, (k * d + 2) doubles per shape of the batch;
- in the first epoch, the C_gt of the step's new pairs, k * k doubles per pair (counted here for
  every step: an upper bound);
- batch norm's sums, the rest of the measured volume, over calls - 3 small all-reduces.
Over a network of bandwidth beta and per-message latency alpha, each of the first three costs
2 (R - 1) alpha + 2 (R - 1) / R * bytes / beta (a ring), each small one ceil(log2 R) (alpha +
bytes / beta) (recursive doubling). This is a model: it leaves out contention, stragglers and
the shared file system.

Two ways to use R ranks:
- strong scaling: the global batch stays (the paper's 4 pairs, about 8 shapes). Every batch must
  hold at least R shapes (gfm-train checks before the first step), and some 4-pair batches have 7,
  so R is at most 4 at this batch size;
- weak scaling: every rank keeps the share it has at R = 2 (half a 4-pair batch), so the global
  batch grows to about 2R pairs (shapes/s is the figure of merit; larger batches change the
  optimization). The coefficients and C_gt then grow with R; S is given two ends, fixed (only the
  optimizer step) and growing with the batch (every rank solving every pair).

Usage (the figures of bench/README.md, "Several processes"):
    bench/mpi_scaling.py --t1 STEPS_PER_S --r2 STEPS_PER_S --a2 SECONDS --bytes B --calls C \
        --weights W [--k 30 --d 128 --shapes-per-batch 7.9] [--prep-seconds S --basis-seconds S --shape-mb M]
"""
import argparse
import math

NETS = [("10 Gb/s, 25 us", 25e-6, 10e9 / 8), ("100 Gb/s, 2 us", 2e-6, 100e9 / 8)]


def ring(ranks, nbytes, alpha, beta):
    return 0.0 if ranks <= 1 else 2 * (ranks - 1) * alpha + 2 * (ranks - 1) / ranks * nbytes / beta


def doubling(ranks, calls, nbytes, alpha, beta):
    if ranks <= 1:
        return 0.0
    rounds = math.ceil(math.log2(ranks))
    return calls * rounds * alpha + rounds * nbytes / beta


class Volumes:
    def __init__(self, a):
        self.grad = 4 * a.weights
        self.per_shape = (a.k * a.d + 2) * 8
        self.per_pair = a.k * a.k * 8
        self.small_calls = max(a.calls - 3, 0)
        self.small = a.bytes - self.grad - a.shapes_per_batch * self.per_shape - 4 * self.per_pair
        if self.small < 0:
            raise SystemExit(f"--bytes {a.bytes:.0f} is less than the gradient, coefficients and C_gt alone")

    def time(self, ranks, shapes, pairs, alpha, beta):
        return (ring(ranks, self.grad, alpha, beta) + ring(ranks, shapes * self.per_shape, alpha, beta) +
                ring(ranks, pairs * self.per_pair, alpha, beta) +
                doubling(ranks, self.small_calls, self.small, alpha, beta))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t1", type=float, required=True, help="steps/s, 1 process x 1 thread")
    ap.add_argument("--r2", type=float, required=True, help="steps/s, 2 ranks x 1 thread")
    ap.add_argument("--a2", type=float, required=True, help="all-reduce seconds per step at 2 ranks")
    ap.add_argument("--bytes", type=float, required=True, help="all-reduce bytes per step (one rank's payload)")
    ap.add_argument("--calls", type=float, required=True, help="all-reduce calls per step")
    ap.add_argument("--weights", type=float, required=True, help="weights of the network")
    ap.add_argument("--k", type=int, default=30, help="the model's k")
    ap.add_argument("--d", type=int, default=128, help="the network's output features")
    ap.add_argument("--shapes-per-batch", type=float, default=7.9, help="distinct shapes in a 4-pair batch")
    ap.add_argument("--label", default="")
    ap.add_argument("--collection", type=float, default=230000, help="shapes to prepare and train on")
    ap.add_argument("--visits", type=float, default=10, help="times each shape goes through the network")
    ap.add_argument("--basis-seconds", type=float, default=0, help="Laplacian basis per shape, 1 thread")
    ap.add_argument("--prep-seconds", type=float, default=0, help="loading and preparing a cached shape, 1 thread")
    ap.add_argument("--shape-mb", type=float, default=0, help="memory per prepared shape, MB")
    a = ap.parse_args()

    T1, T2 = 1 / a.t1, 1 / a.r2
    P = 2 * (T1 - T2 + a.a2)
    S = T1 - P
    if S < 0:
        print(f"(the fit gives S = {S * 1e3:.1f} ms < 0: the two-rank run scales better than linearly; S set to 0)")
        S, P = 0.0, T1
    v = Volumes(a)
    print(f"{a.label}: T(1) = {T1 * 1e3:.1f} ms, T(2) = {T2 * 1e3:.1f} ms, A(2) = {a.a2 * 1e3:.2f} ms measured; "
          f"P = {P * 1e3:.1f} ms, S = {S * 1e3:.1f} ms; per step: gradient {v.grad / 1e6:.2f} MB, coefficients "
          f"{a.shapes_per_batch * v.per_shape / 1e3:.1f} kB, C_gt {4 * v.per_pair / 1e3:.1f} kB, "
          f"{v.small_calls:.0f} batch-norm sums of {v.small / 1e3:.1f} kB in all")

    print("\nstrong scaling (global batch of 4 pairs, one rank per node): step time in ms, speedup over 1")
    print("| nodes | " + " | ".join(n for n, _, _ in NETS) + " |")
    print("| ---: | " + " | ".join("---:" for _ in NETS) + " |")
    for R in [1, 2, 4]:
        cells = []
        for _, alpha, beta in NETS:
            t = P / R + S + v.time(R, a.shapes_per_batch, 4, alpha, beta)
            cells.append(f"{t * 1e3:.1f} ({T1 / t:.2f}x)")
        print(f"| {R} | " + " | ".join(cells) + " |")

    share = a.shapes_per_batch / 2  # shapes per rank at R = 2 (2 pairs)
    print(f"\nweak scaling ({share:.2f} shapes per rank, about 2R pairs a step): shapes/s and efficiency against "
          "R ranks that never wait for each other, with S fixed / S growing with the batch")
    print("| nodes | " + " | ".join(n for n, _, _ in NETS) + " |")
    print("| ---: | " + " | ".join("---:" for _ in NETS) + " |")
    stop = {}
    for R in [1, 2, 4, 8, 16, 32, 64, 128, 256, 1024]:
        cells = []
        for name, alpha, beta in NETS:
            ar = v.time(R, share * R, 2 * R, alpha, beta)
            cell = []
            # S was measured with 4 pairs a step; R ranks with `share` shapes each hold 2R pairs.
            for variant, serial, alone in (("fixed", S, S), ("growing", S * R / 2, S / 2)):
                one = share / (P / 2 + alone)  # shapes/s of one rank with its share, no all-reduce
                t = P / 2 + serial + ar
                eff = share / t / one
                if eff < 0.5 and (name, variant) not in stop:
                    stop[(name, variant)] = R
                cell.append(f"{R * share / t:.0f} ({100 * eff:.0f}%)")
            cells.append(" / ".join(cell))
        print(f"| {R} | " + " | ".join(cells) + " |")
    for name, _, _ in NETS:
        for variant in ("fixed", "growing"):
            print(f"{name}, S {variant}: efficiency falls below 50% at "
                  f"{stop.get((name, variant), 'more than 1024')} nodes")

    if a.basis_seconds > 0 or a.prep_seconds > 0:
        n = a.collection
        print(f"\n{n:.0f} shapes, each through the network {a.visits:.0f} times (weak scaling, 100 Gb/s, S fixed):")
        print("| nodes | bases (split over the ranks) | loading and preparing (every rank, all shapes) | "
              "training | memory per rank |")
        print("| ---: | ---: | ---: | ---: | ---: |")
        for R in [1, 8, 64]:
            bases = n * a.basis_seconds / R
            prep = n * a.prep_seconds
            t = P / 2 + S + v.time(R, share * R, 2 * R, 2e-6, 100e9 / 8)
            steps = n * a.visits / (R * share)
            train = steps * t
            print(f"| {R} | {bases / 3600:.1f} h | {prep / 3600:.1f} h | {train / 3600:.1f} h | "
                  f"{n * a.shape_mb / 1e6:.2f} TB |")


if __name__ == "__main__":
    main()
