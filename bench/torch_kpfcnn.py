#!/usr/bin/env python3
"""The PyTorch peer of bench_network: gfm's feature extractor (KPFCNN, rigid KPConv) written the
usual PyTorch way, on the inputs that `bench_network export` wrote (stacked pyramid of one pair,
neighbour lists, upsample indices, kernel points, flat weights, input features, an output
gradient R), so that both sides compute the same function with the same weights.

    torch_kpfcnn.py check DIR                 float64 autograd vs gfm's double gradient (out64/grads64)
    torch_kpfcnn.py time DIR [--reps N] [--threads 2] [--style flat|kpconv]
    torch_kpfcnn.py profile DIR [--threads 2] torch.profiler table of one forward + backward
    torch_kpfcnn.py summary RESULTS.jsonl [--check FILE] [--breakdown FILE]...   markdown tables

The network (gfm/nn/kpfcnn.h, blocks.h): KPConv h = max(0, 1 - ||(y_j - x_i) - z_k|| / sigma),
shadow neighbours (index N) are a far point with feature 0; Unary = linear without bias + batch
norm over the batch (biased variance, eps 1e-5) + LeakyReLU(0.1); ResnetB bottleneck mid = cout/4,
shortcut linear + BN when the widths differ, max-pooled over the real neighbours in strided
blocks; decoder = nearest upsample + concat [upsampled, skip] + unary.
"""
import argparse
import json
import os
import resource
import statistics
import sys
import time

import numpy as np


def load(d):
    man = json.load(open(os.path.join(d, "manifest.json")))
    levels = []
    for l, m in enumerate(man["levels"]):
        p = os.path.join(d, f"level{l}_")
        n = m["n"]
        levels.append(
            dict(
                points=np.fromfile(p + "points.f64", "<f8").reshape(3, n).T,  # written column-major
                conv=np.fromfile(p + "conv.i32", "<i4").reshape(m["conv"]),
                pool=np.fromfile(p + "pool.i32", "<i4").reshape(m["pool"]),
                up=np.fromfile(p + "up.i32", "<i4"),
            )
        )
    kernels = {}
    for i, c in enumerate(man["convs"]):
        k = np.fromfile(os.path.join(d, f"kernel{i}.f64"), "<f8").reshape(3, c["K"]).T
        kernels[c["name"]] = (k, c["sigma"])
    n0 = man["levels"][0]["n"]
    data = dict(
        levels=levels,
        kernels=kernels,
        params=np.fromfile(os.path.join(d, "params.f32"), "<f4"),
        x0=np.fromfile(os.path.join(d, "x0.f32"), "<f4").reshape(n0, man["in_features"]),
        R=np.fromfile(os.path.join(d, "R.f32"), "<f4").reshape(n0, man["out_features"]),
    )
    return man, data


class KPFCNN:
    def __init__(self, man, data, dtype, style="flat"):
        import torch

        self.torch = torch
        self.F = torch.nn.functional
        self.style = style
        self.widths = man["widths"]

        def T(a):
            return torch.from_numpy(np.ascontiguousarray(a)).to(dtype)

        def I(a):
            return torch.from_numpy(np.ascontiguousarray(a).astype(np.int64))

        self.points = [T(l["points"]) for l in data["levels"]]
        self.conv = [I(l["conv"]) for l in data["levels"]]
        self.pool = [I(l["pool"]) for l in data["levels"]]
        self.up = [I(l["up"]) for l in data["levels"]]
        self.kernels = {n: (T(k), s) for n, (k, s) in data["kernels"].items()}
        flat = data["params"]
        self.P = {}
        for s in man["params"]:
            a = flat[s["offset"] : s["offset"] + s["rows"] * s["cols"]].reshape(s["rows"], s["cols"])
            self.P[s["name"]] = T(a).requires_grad_()
        self.x0 = T(data["x0"])
        self.R = T(data["R"])

    # --- layers
    def kpconv(self, name, q, s, nbr, x):
        torch = self.torch
        kernel, sigma = self.kernels[name]
        W = self.P[name + "/W"]  # (K cin) by cout, block k = W_k
        K, cin = kernel.shape[0], x.shape[1]
        s = torch.cat([s, torch.full_like(s[:1], 1e6)], 0)  # shadow point: far away ...
        x = torch.cat([x, torch.zeros_like(x[:1])], 0)  # ... with feature 0
        rel = s[nbr] - q.unsqueeze(1)  # n, H, 3
        diff = rel.unsqueeze(2) - kernel  # n, H, K, 3
        h = torch.clamp(1 - torch.sqrt((diff * diff).sum(-1)) / sigma, min=0)  # n, H, K
        g = torch.matmul(h.transpose(1, 2), x[nbr])  # n, K, cin
        if self.style == "kpconv":  # KPConv-PyTorch: one matmul per kernel point, then the sum
            return torch.matmul(g.permute(1, 0, 2), W.view(K, cin, -1)).sum(0)
        return g.reshape(q.shape[0], K * cin) @ W

    def bn(self, name, x):
        return self.F.batch_norm(x, None, None, self.P[name + "/gamma"][0], self.P[name + "/beta"][0], training=True, eps=1e-5)

    def act(self, x):
        return self.F.leaky_relu(x, 0.1)

    def unary(self, name, x, activate=True):
        y = self.bn(name + "/bn", x @ self.P[name + "/linear/W"])
        return self.act(y) if activate else y

    def maxpool(self, x, nbr):
        torch = self.torch
        xp = torch.cat([x, torch.full_like(x[:1], float("-inf"))], 0)  # real neighbours only
        m = xp[nbr].max(dim=1).values
        return torch.where(torch.isinf(m), torch.zeros_like(m), m)

    def resnetb(self, name, x, q, s, nbr, strided):
        u = self.unary(name + "/unary1", x)
        c = self.act(self.bn(name + "/kpconv_bn", self.kpconv(name + "/kpconv", q, s, nbr, u)))
        main = self.unary(name + "/unary2", c, activate=False)
        sc = self.maxpool(x, nbr) if strided else x
        if name + "/shortcut/linear/W" in self.P:
            sc = self.unary(name + "/shortcut", sc, activate=False)
        return self.act(main + sc)

    def forward(self, x0):
        p, L = self.points, len(self.widths)
        x = self.act(self.bn("enc0/simple/bn", self.kpconv("enc0/simple/kpconv", p[0], p[0], self.conv[0], x0)))
        skips = []
        for l in range(L):
            if l > 0:
                x = self.resnetb(f"enc{l}/strided", x, p[l], p[l - 1], self.pool[l - 1], True)
            x = self.resnetb(f"enc{l}/resnetb", x, p[l], p[l], self.conv[l], False)
            skips.append(x)
        for l in range(L - 2, -1, -1):
            x = self.unary(f"dec{l}/unary", self.torch.cat([x[self.up[l]], skips[l]], 1))
        return x

    def zero_grad(self):
        for t in self.P.values():
            t.grad = None


def rss_mb():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def max_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rel(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def cmd_check(args):
    import torch

    man, data = load(args.dir)
    torch.set_num_threads(args.threads)
    res = {"bench": "check", "dir": args.dir, "widths": ",".join(map(str, man["widths"])), "torch": torch.__version__}
    for dtype, tag, out_file, grad_file, ftype in (
        (torch.float64, "f64", "out64.f64", "grads64.f64", "<f8"),
        (torch.float32, "f32", "out32.f32", "grads32.f32", "<f4"),
    ):
        net = KPFCNN(man, data, dtype, args.style)
        out = net.forward(net.x0)
        (net.R * out).sum().backward()
        ref_out = np.fromfile(os.path.join(args.dir, out_file), ftype).reshape(out.shape)
        ref_g = np.fromfile(os.path.join(args.dir, grad_file), ftype)
        per = {}
        for s in man["params"]:
            g = net.P[s["name"]].grad.numpy()
            per[s["name"]] = rel(g.ravel(), ref_g[s["offset"] : s["offset"] + s["rows"] * s["cols"]])
        worst = max(per, key=per.get)
        res[tag] = {
            "out_rel": rel(out.detach().numpy(), ref_out),
            "grad_rel_max": per[worst],
            "grad_rel_worst": worst,
            "grad_rel_median": statistics.median(per.values()),
            "tensors": len(per),
            "per_tensor": per,
        }
    print(json.dumps(res))


def cmd_time(args):
    import torch

    rss_import = rss_mb()
    man, data = load(args.dir)
    torch.set_num_threads(args.threads)
    net = KPFCNN(man, data, torch.float32, args.style)
    rss0 = rss_mb()
    fwd, fwdbwd, cpu = [], [], []
    for r in range(args.reps + 1):  # the first run is a warm-up
        net.zero_grad()
        c0 = time.process_time()
        t0 = time.perf_counter()
        out = net.forward(net.x0)
        t1 = time.perf_counter()
        out.backward(net.R)
        t2 = time.perf_counter()
        c1 = time.process_time()
        del out
        if r:
            fwd.append(t1 - t0)
            fwdbwd.append(t2 - t0)
            cpu.append(c1 - c0)
    res = {
        "bench": "network",
        "impl": "torch",
        "style": args.style,
        "torch": torch.__version__,
        "widths": ",".join(map(str, man["widths"])),
        "points": [l["n"] for l in man["levels"]],
        "params": man["num_params"],
        "threads": torch.get_num_threads(),
        "reps": args.reps,
        "fwd_s": statistics.median(fwd),
        "fwdbwd_s": statistics.median(fwdbwd),
        "fwdbwd_runs": fwdbwd,
        "fwdbwd_cpu_s": statistics.median(cpu),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", ""),
        "load": os.getloadavg()[0],
        "rss_after_import_mb": rss_import,
        "rss_before_mb": rss0,
        "rss_rise_fwdbwd_mb": max_rss_mb() - rss0,
        "max_rss_mb": max_rss_mb(),
    }
    print(json.dumps(res))


def cmd_profile(args):
    import torch
    from torch.profiler import ProfilerActivity, profile

    man, data = load(args.dir)
    torch.set_num_threads(args.threads)
    net = KPFCNN(man, data, torch.float32, args.style)
    net.forward(net.x0).backward(net.R)
    net.zero_grad()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        net.forward(net.x0).backward(net.R)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.rows))


def fmt(x, d=3):
    return "" if x is None else f"{x:.{d}f}"


def cmd_summary(args):
    runs = [json.loads(l) for l in open(args.results) if l.strip().startswith("{")]
    gemm = [r for r in runs if r.get("bench") == "gemm"]
    net = [r for r in runs if r.get("bench") == "network"]

    def config(r):
        return f"{r['threads']}" + (f" {r['omp_wait_policy'].lower()}" if r.get("omp_wait_policy") else "")

    keys = []
    for r in net:
        if (r["widths"], config(r)) not in keys:
            keys.append((r["widths"], config(r)))

    def med(rs, key):
        v = [r[key] for r in rs if key in r]
        return statistics.median(v) if v else None

    print("| widths | threads | points per level (pair) | weights | gfm fwd+bwd s | torch fwd+bwd s | torch/gfm "
          "| CPU s gfm / torch | gfm train step s | gfm heap peak, step MB | RSS rise gfm / torch MB "
          "| max RSS gfm / torch MB | load | runs |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for w, c in keys:
        g = [r for r in net if r["widths"] == w and config(r) == c and r["impl"] == "gfm"]
        t = [r for r in net if r["widths"] == w and config(r) == c and r["impl"] == "torch"]
        gb, tb = med(g, "fwdbwd_s"), med(t, "fwdbwd_s")
        pts = (g or t)[0]["points"]
        print(
            f"| {w} | {c} | {' / '.join(map(str, pts))} | {(g or t)[0]['params'] / 1e6:.2f} M | {fmt(gb)} | {fmt(tb)} | "
            f"{fmt(tb / gb if gb and tb else None, 2)} | {fmt(med(g, 'fwdbwd_cpu_s'))} / {fmt(med(t, 'fwdbwd_cpu_s'))} | "
            f"{fmt(med(g, 'step_s'))} | {fmt(med(g, 'heap_peak_step_mb'), 0)} | "
            f"{fmt(med(g, 'rss_rise_fwdbwd_mb'), 0)} / {fmt(med(t, 'rss_rise_fwdbwd_mb'), 0)} | "
            f"{fmt(med(g, 'max_rss_mb'), 0)} / {fmt(med(t, 'max_rss_mb'), 0)} | {fmt(med(g + t, 'load'), 1)} | "
            f"{len(g)}+{len(t)} |"
        )
    print()
    print(f"Plain Eigen float GEMM on this machine (median of {len(gemm)} runs, GFLOP/s, 1 thread / 2 threads): "
          + "; ".join(f"{n}^3 {fmt(med(gemm, f'gflops_1t_{n}'), 1)} / {fmt(med(gemm, f'gflops_2t_{n}'), 1)}"
                      for n in (512, 1024, 2048)) + ".")
    print("Per process (median of its runs), fwd+bwd s:")
    for w, c in keys:
        g = [r for r in net if r["widths"] == w and config(r) == c and r["impl"] == "gfm"]
        t = [r for r in net if r["widths"] == w and config(r) == c and r["impl"] == "torch"]
        print(f"    {w}, {c} threads: gfm " + " / ".join(fmt(r["fwdbwd_s"]) for r in g)
              + ", torch " + " / ".join(fmt(r["fwdbwd_s"]) for r in t)
              + f"; forward alone gfm {fmt(med(g, 'fwd_s'))}, torch {fmt(med(t, 'fwd_s'))}"
              + f"; gfm heap peak of the network pass {fmt(med(g, 'heap_peak_fwdbwd_mb'), 0)} MB")
    for path in args.breakdown or []:
        if not os.path.exists(path):
            continue
        b = json.load(open(path))
        print()
        layers = sorted((l for l in b["layers"] if l["gflop"] > 0), key=lambda l: -l["gflop"])[:4]
        k = b["kinds"]
        tot = sum(v["fwd_s"] + v["bwd_s"] for v in k.values())
        share = ", ".join(f"{n} {100 * (v['fwd_s'] + v['bwd_s']) / tot:.0f}%" for n, v in
                          sorted(k.items(), key=lambda kv: -(kv[1]["fwd_s"] + kv[1]["bwd_s"])))
        print(f"Breakdown {b['widths']}, {b['threads']} threads{' ' + b.get('omp_wait_policy', '').lower() if b.get('omp_wait_policy') else ''} (sum of layers {b['sum_of_layers_s']:.3f} s, whole pass {b['whole_fwdbwd_s']:.3f} s): {share}.")
        print(f"  KPConv {k['kpconv']['gflops']:.1f} GFLOP/s over whole layers (its GEMMs alone: "
              f"{k['kpconv']['gflop'] / k['kpconv']['gemm_alone_s']:.1f}), linear {k['linear']['gflops']:.1f} GFLOP/s; largest:")
        for l in layers:
            t = l["fwd_s"] + l["bwd_s"]
            alone = ""
            if "gemm_alone_fwd_s" in l:
                alone = f", GEMMs alone {l['gflop'] / (l['gemm_alone_fwd_s'] + l['gemm_alone_bwd_s']):.1f}"
            print(f"    {l['name']} ({l['rows']} x {l['cin']} -> {l['cout']}): {l['gflop']:.2f} GFLOP in {t:.4f} s = "
                  f"{l['gflop'] / t:.1f} GFLOP/s{alone}")
    for path in args.check or []:
        if not os.path.exists(path):
            continue
        c = json.loads(open(path).read().strip().splitlines()[-1])
        print()
        for tag, what in (("f64", "float64 autograd vs gfm KPFCNN<double>"), ("f32", "float32 torch vs gfm float")):
            x = c[tag]
            print(f"Cross-check {c['widths']}, {what}: output max rel. diff {x['out_rel']:.1e}; weight gradients "
                  f"({x['tensors']} tensors) max rel. diff {x['grad_rel_max']:.1e} ({x['grad_rel_worst']}), "
                  f"median {x['grad_rel_median']:.1e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("check", "time", "profile"):
        p = sub.add_parser(name)
        p.add_argument("dir")
        p.add_argument("--threads", type=int, default=2)
        p.add_argument("--reps", type=int, default=5)
        p.add_argument("--rows", type=int, default=20)
        p.add_argument("--style", choices=("flat", "kpconv"), default="flat",
                       help="flat: one GEMM (n, K cin) x (K cin, cout); kpconv: K matmuls then a sum (KPConv-PyTorch)")
    p = sub.add_parser("summary")
    p.add_argument("results")
    p.add_argument("--check", action="append")
    p.add_argument("--breakdown", action="append")
    args = ap.parse_args()
    {"check": cmd_check, "time": cmd_time, "profile": cmd_profile, "summary": cmd_summary}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
