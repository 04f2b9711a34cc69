#!/usr/bin/env python3
"""Python peers of gfm's geometry benchmarks (bench only; the toolkit never imports Python).

  bench_peers.py eigs DIR --k 30,100,200 [--reps R]
      Loads DIR/W.mtx and DIR/mass.txt (written by bench_eigs --export) and solves
      W phi = lambda M phi with pyFM's own call, pyFM.mesh.laplacian.laplacian_spectrum
      (= scipy.sparse.linalg.eigsh(W, k, M=diag(mass), sigma=-0.01)). One JSON line per run;
      eigenvalues to DIR/evals_py_k<k>.txt.
  bench_peers.py zoomout DIR [--reps R] [--n-jobs J]
      Loads what bench_zoomout --export wrote and runs pyFM.refine.zoomout.zoomout_refine on
      the same initial map in the same bases; point map to DIR/T12_py.txt.
  bench_peers.py summary RESULTS.jsonl --eigs-dirs D1,D2 --zoomout-dir D [--vts1 A.vts --vts2 B.vts]
      Medians, ratios, eigenvalue agreement and point-map agreement as a Markdown table.
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import scipy
import scipy.io
import scipy.sparse as sp


def _load_cached(path, loader):
    """Text files are slow to parse: keep a .npy/.npz next to them (rebuilt when older)."""
    cache = path + (".npz" if path.endswith(".mtx") else ".npy")
    if os.path.exists(cache) and os.path.getmtime(cache) >= os.path.getmtime(path):
        return sp.load_npz(cache) if cache.endswith(".npz") else np.load(cache)
    obj = loader(path)
    if cache.endswith(".npz"):
        sp.save_npz(cache, obj)
    else:
        np.save(cache, obj)
    return obj


def load_matrix(path):
    return _load_cached(path, lambda p: np.loadtxt(p, ndmin=2))


def emit(rec):
    print(json.dumps(rec), flush=True)


def cmd_eigs(a):
    from pyFM.mesh.laplacian import laplacian_spectrum

    W = _load_cached(os.path.join(a.dir, "W.mtx"), lambda p: sp.csc_matrix(scipy.io.mmread(p)))
    mass = _load_cached(os.path.join(a.dir, "mass.txt"), lambda p: np.loadtxt(p))
    A = sp.diags(mass, format="csc")
    name = a.name or os.path.basename(os.path.normpath(a.dir))
    for k in [int(x) for x in a.k.split(",")]:
        for r in range(a.reps):
            t0 = time.perf_counter()
            evals, evecs = laplacian_spectrum(W, A, spectrum_size=k)
            secs = time.perf_counter() - t0
            order = np.argsort(evals)
            evals = evals[order]
            emit({"bench": "eigs", "impl": "pyFM", "mesh": name, "n": W.shape[0], "k": k, "seconds": secs,
                  "lambda_max": float(evals[-1])})
            if r == 0:
                np.savetxt(os.path.join(a.dir, f"evals_py_k{k}.txt"), evals, fmt="%.17g")


def cmd_zoomout(a):
    from pyFM.refine.zoomout import zoomout_refine

    d = a.dir
    C = load_matrix(os.path.join(d, "C21_init.txt"))
    Phi1 = load_matrix(os.path.join(d, "Phi1.txt"))
    Phi2 = load_matrix(os.path.join(d, "Phi2.txt"))
    mass1 = load_matrix(os.path.join(d, "mass1.txt")).ravel()
    k0, k1, step = (int(x) for x in a.schedule.split(":"))
    nit = (k1 - k0 + step - 1) // step
    # gfm runs zoomout(C21, Phi_a = Phi2, Phi_b = Phi1, mass_b = mass1) and returns T_ba = T12.
    # In pyFM's names (FM_12, evects1, evects2, A2) -> p2p_21 that is FM_12 = C21,
    # evects1 = Phi2 (the target's basis), evects2 = Phi1, A2 = diag(mass1); p2p_21 = T12.
    A2 = sp.diags(mass1, format="csr")
    for r in range(a.reps):
        t0 = time.perf_counter()
        FM, p2p = zoomout_refine(C[:k0, :k0], Phi2, Phi1, nit=nit, step=step, A2=A2, return_p2p=True,
                                 n_jobs=a.n_jobs)
        secs = time.perf_counter() - t0
        emit({"bench": "zoomout", "impl": "pyFM", "n1": Phi1.shape[0], "n2": Phi2.shape[0], "schedule": a.schedule,
              "seconds": secs, "n_jobs": a.n_jobs})
        if r == 0:
            np.savetxt(os.path.join(d, "T12_py.txt"), p2p, fmt="%d")


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def cmd_summary(a):
    recs = [json.loads(line) for line in open(a.results) if line.strip().startswith("{")]
    out = []
    out.append("| benchmark | n | k | gfm median s | pyFM median s | pyFM/gfm | runs | max rel. eigenvalue diff |")
    out.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    dirs = {os.path.basename(os.path.normpath(d)): d for d in (a.eigs_dirs.split(",") if a.eigs_dirs else [])}
    keys = sorted({(r["mesh"], r["n"], r["k"]) for r in recs if r["bench"] == "eigs"}, key=lambda t: (t[1], t[2]))
    for mesh, n, k in keys:
        g = [r["seconds"] for r in recs if r["bench"] == "eigs" and r["impl"] == "gfm" and r["mesh"] == mesh and
             r["k"] == k and r.get("ncv", 0) == 0]
        p = [r["seconds"] for r in recs if r["bench"] == "eigs" and r["impl"] == "pyFM" and r["mesh"] == mesh and
             r["k"] == k]
        diff = "n/a"
        d = dirs.get(mesh)
        if d and os.path.exists(os.path.join(d, f"evals_gfm_k{k}.txt")) and os.path.exists(
                os.path.join(d, f"evals_py_k{k}.txt")):
            eg = np.loadtxt(os.path.join(d, f"evals_gfm_k{k}.txt"))
            ep = np.loadtxt(os.path.join(d, f"evals_py_k{k}.txt"))
            # relative to max(1, |lambda|): lambda_0 ~ 1e-13 has no meaningful relative error.
            diff = f"{np.max(np.abs(eg - ep) / np.maximum(1.0, np.abs(ep))):.1e}"
        out.append(f"| eigs {mesh} | {n} | {k} | {median(g):.3f} | {median(p):.3f} | {median(p) / median(g):.2f} | "
                   f"{len(g)}+{len(p)} | {diff} |")
    zg = [r["seconds"] for r in recs if r["bench"] == "zoomout" and r["impl"] == "gfm"]
    zp = [r["seconds"] for r in recs if r["bench"] == "zoomout" and r["impl"] == "pyFM"]
    if zg or zp:
        z = next(r for r in recs if r["bench"] == "zoomout")
        out.append(f"| zoomout {z.get('pair', '')} {z['schedule']} | {z['n1']}/{z['n2']} | 100 | {median(zg):.3f} | "
                   f"{median(zp):.3f} | {median(zp) / median(zg):.2f} | {len(zg)}+{len(zp)} | |")
    print("\n".join(out))
    if a.zoomout_dir:
        d = a.zoomout_dir
        tg = np.loadtxt(os.path.join(d, "T12_gfm.txt"), dtype=int)
        tp = np.loadtxt(os.path.join(d, "T12_py.txt"), dtype=int)
        print(f"\nZoomOut point maps T12 (gfm vs pyFM): {np.mean(tg == tp) * 100:.2f}% identical entries "
              f"({int(np.sum(tg != tp))} of {tg.size} differ)")
        if a.vts1 and a.vts2:
            v1 = np.loadtxt(a.vts1, dtype=int) - 1
            v2 = np.loadtxt(a.vts2, dtype=int) - 1
            V2 = load_matrix(os.path.join(d, "V2.txt"))
            maps = [("gfm", tg), ("pyFM", tp)]
            if os.path.exists(os.path.join(d, "T12_init.txt")):
                maps.insert(0, ("init", np.loadtxt(os.path.join(d, "T12_init.txt"), dtype=int)))
            for label, T in maps:
                e = np.linalg.norm(V2[T[v1]] - V2[v2], axis=1)
                print(f"  {label:5s} error vs ground truth (Euclidean on the unit-area target, x100): "
                      f"mean {100 * e.mean():.3f}, median {100 * np.median(e):.3f}")
    print(f"\n(numpy {np.__version__}, scipy {scipy.__version__}; medians over interleaved runs)")


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("eigs")
    e.add_argument("dir")
    e.add_argument("--k", default="30,100,200")
    e.add_argument("--reps", type=int, default=1)
    e.add_argument("--name", default="")
    z = sub.add_parser("zoomout")
    z.add_argument("dir")
    z.add_argument("--reps", type=int, default=1)
    z.add_argument("--schedule", default="30:100:1")
    z.add_argument("--n-jobs", type=int, default=None)
    s = sub.add_parser("summary")
    s.add_argument("results")
    s.add_argument("--eigs-dirs", default="")
    s.add_argument("--zoomout-dir", default="")
    s.add_argument("--vts1", default="")
    s.add_argument("--vts2", default="")
    a = ap.parse_args()
    {"eigs": cmd_eigs, "zoomout": cmd_zoomout, "summary": cmd_summary}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
