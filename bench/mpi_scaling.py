#!/usr/bin/env python3
"""A model of data-parallel training over N nodes, fitted to two measured step rates.

Inputs are what bench/train_throughput.sh prints for one process of one thread ("t1") and two
ranks of one thread ("r2"), the collectives' volume, count and time per step of the two-rank run,
and the weight count from gfm-train's log. The step time of R ranks is modelled as

    T(R) = P / R + S + A(R)

P: the work that splits over the ranks (the network's forward and backward of the batch's shapes,
the pairs' solves, the C_gt fits and Adam, each on its slice of the weights), S: what the fit
leaves on every rank (the log, the batch's bookkeeping, imbalance and waits between the ranks),
A(R): the collectives. T(1) = P + S and T(2) = P / 2 + S + A2 (A2 measured, waits included)
give P and S.

A step's collectives (gfm-train, src/train/trainer.cpp and include/gfm/nn/geomfmaps.h):
- the gradient, 4 bytes per weight, reduce-scattered (each rank gets the sums of its slice),
  and after Adam the weights all-gathered (gfm-train logs the whole buffer for the first and
  this rank's slice, half of it at R = 2, for the second);
- the batch's spectral coefficients, (k * d + 2) doubles per shape of the batch;
- each pair's loss and coefficient gradients, (2 + 2 k d) doubles per pair;
- in the first epoch, the C_gt of the step's new pairs, k * k doubles per pair (counted here for
  every step: an upper bound);
- batch norm's sums, the rest of the measured volume, over calls - 5 small all-reduces.
Over a network of bandwidth beta and per-message latency alpha, the reduce-scatter and the
all-gather together cost 2 (R - 1) alpha + 2 (R - 1) / R * bytes / beta (two rings), as does
each of the three all-reduces after them, each small one ceil(log2 R) (alpha + bytes / beta)
(recursive doubling). This is a model: it leaves out contention, stragglers and the shared file
system.

Two ways to use R ranks:
- strong scaling: the global batch stays (the paper's 4 pairs, about 8 shapes). Every batch must
  hold at least R shapes (gfm-train checks before the first step), and some 4-pair batches have 7,
  so R is at most 4 at this batch size;
- weak scaling: every rank keeps the share it has at R = 2 (half a 4-pair batch), so the global
  batch grows to about 2R pairs (shapes/s is the figure of merit; larger batches change the
  optimization). The coefficients, the pairs' results and C_gt then grow with R; S stays
  (nothing that grows with the batch is repeated on every rank since the pairs are split).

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
        self.per_pair_result = (2 + 2 * a.k * a.d) * 8
        self.small_calls = max(a.calls - 5, 0)
        self.small = (a.bytes - 1.5 * self.grad - a.shapes_per_batch * self.per_shape -
                      4 * (self.per_pair + self.per_pair_result))
        if self.small < 0:
            raise SystemExit(f"--bytes {a.bytes:.0f} is less than the gradient, coefficients, pairs and C_gt alone")

    def time(self, ranks, shapes, pairs, alpha, beta):
        return (ring(ranks, self.grad, alpha, beta) + ring(ranks, shapes * self.per_shape, alpha, beta) +
                ring(ranks, pairs * (self.per_pair + self.per_pair_result), alpha, beta) +
                doubling(ranks, self.small_calls, self.small, alpha, beta))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t1", type=float, required=True, help="steps/s, 1 process x 1 thread")
    ap.add_argument("--r2", type=float, required=True, help="steps/s, 2 ranks x 1 thread")
    ap.add_argument("--a2", type=float, required=True, help="collectives' seconds per step at 2 ranks (allreduce_seconds)")
    ap.add_argument("--bytes", type=float, required=True, help="collectives' bytes per step (allreduce_bytes, one rank's payload)")
    ap.add_argument("--calls", type=float, required=True, help="collectives per step (allreduce_calls)")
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
          f"{a.shapes_per_batch * v.per_shape / 1e3:.1f} kB, pairs {4 * v.per_pair_result / 1e3:.1f} kB, "
          f"C_gt {4 * v.per_pair / 1e3:.1f} kB, "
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
          "R ranks that never wait for each other")
    print("| nodes | " + " | ".join(n for n, _, _ in NETS) + " |")
    print("| ---: | " + " | ".join("---:" for _ in NETS) + " |")
    stop = {}
    one = share / (P / 2 + S)  # shapes/s of one rank with its share, no collectives
    for R in [1, 2, 4, 8, 16, 32, 64, 128, 256, 1024]:
        cells = []
        for name, alpha, beta in NETS:
            t = P / 2 + S + v.time(R, share * R, 2 * R, alpha, beta)
            eff = share / t / one
            if eff < 0.5 and name not in stop:
                stop[name] = R
            cells.append(f"{R * share / t:.0f} ({100 * eff:.0f}%)")
        print(f"| {R} | " + " | ".join(cells) + " |")
    for name, _, _ in NETS:
        print(f"{name}: efficiency falls below 50% at {stop.get(name, 'more than 1024')} nodes")

    if a.basis_seconds > 0 or a.prep_seconds > 0:
        n = a.collection
        print(f"\n{n:.0f} shapes, each through the network {a.visits:.0f} times (weak scaling, 100 Gb/s):")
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
