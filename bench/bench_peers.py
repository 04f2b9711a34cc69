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
  bench_peers.py match SOURCE TARGET OUT.map [--k 30] [--k-store 100] [--zoomout 30:100:1] [--n-jobs J]
      The whole gfm-match pipeline with pyFM's own API (see cmd_match); writes the source -> target
      point map like gfm-match (line i = 0-based target vertex of source vertex i). Timed inside Python
      from loading the meshes to writing the map (interpreter start and imports excluded).
  bench_peers.py summary RESULTS.jsonl --eigs-dirs D1,D2 --zoomout-dir D [--vts1 A.vts --vts2 B.vts]
                 [--match-dir D --match-target TARGET.off]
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


def _proc_status_kb(field):
    """VmRSS / VmHWM of this process in kB (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def cmd_match(a):
    """gfm-match SOURCE TARGET OUT.map, rebuilt from pyFM's own API.

    Mesh roles are swapped on purpose: FunctionalMapping(mesh1=TARGET, mesh2=SOURCE). pyFM's FM_12 then maps
    functions on the target to functions on the source (= gfm's C21) and the point map it induces, p2p_21, gives
    for every vertex of mesh2 (the source) a vertex of mesh1 (the target) = gfm's T12, the direction gfm-match
    writes. ZoomOut's A2 = mesh2.A is then the source mass, as in gfm::zoomout(C21, Phi2, Phi1, M1).
    """
    import pyFM.refine
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    k0, k1, step = (int(x) for x in a.zoomout.split(":"))
    nit = (k1 - k0 + step - 1) // step
    k_store = max(a.k_store, k1)
    rss0 = _proc_status_kb("VmRSS")
    t0 = time.perf_counter()
    # Read + normalize: normalize=True = area_normalize (unit area) + centre on the area-weighted centre of
    # mass (gfm centres on the vertex mean; a translation changes neither the spectrum nor the map).
    target = TriMesh.load(a.target, normalize=True)
    source = TriMesh.load(a.source, normalize=True)
    # Cotangent Laplacian, lumped mass, k_store eigenpairs (scipy eigsh shift-invert), no intrinsic triangulation.
    target.process(k=k_store, intrinsic=False)
    source.process(k=k_store, intrinsic=False)
    model = FunctionalMapping(target, source)
    # WKS, n_descr energies from all k_store eigenpairs (gfm: --num-descriptors 100, --descriptor-eigs 0 = all
    # stored), columns L2-normalized with the mass (as gfm). preprocess() reuses the spectra computed above.
    model.preprocess(n_descr=a.n_descr, descr_type="WKS", k_process=k_store, k_descr=k_store)
    # Only descriptor preservation + Laplacian commutativity with the plain (mu_i - lambda_j)^2 mask, weighted
    # like gfm's RegularizedFmap: ||C A - B||^2 + lambda sum_ij C_ij^2 (mu_i - lambda_j)^2. With
    # normalize_weights=False pyFM divides the Laplacian weight by the mask's sum S, so w_lap = lambda * S
    # (w_descr = 1) gives exactly gfm's ratio. pyFM keeps column 0 of C fixed at (+-1, 0, ..., 0) and solves
    # with L-BFGS-B; gfm solves the normal equations exactly. The weights leave the energy ~1e-5 in absolute
    # terms, so with fit()'s default tolerances (factr 1e7, pgtol 1e-5) L-BFGS-B stops after ~20 iterations,
    # ~70% (relative Frobenius) away from the minimiser; factr 1e2 / pgtol 1e-12 (as fit()'s docstring
    # suggests) run it to convergence (~1200 iterations, within ~4% of gfm's exact minimiser without the
    # column-0 constraint).
    ev_t, ev_s = model.mesh1.eigenvalues[:a.k], model.mesh2.eigenvalues[:a.k]
    S = float(np.sum(np.square(ev_t[None, :] - ev_s[:, None])))
    w_lap = a.lam * S
    t_fit0 = time.perf_counter()
    model.fit(K=a.k, w_descr=1.0, w_lap=w_lap, w_dcomm=0, w_orient=0, use_resolvent_laplacian=False,
              normalize_weights=False, optinit="zeros", factr=a.factr, pgtol=a.pgtol)
    t_fit = time.perf_counter()
    # ZoomOut k0 -> k1 by step on the full meshes, then the point map of the final map.
    FM_zo, p2p = pyFM.refine.mesh_zoomout_refine(model.FM_12[:k0, :k0], model.mesh1, model.mesh2, nit=nit,
                                                 step=step, return_p2p=True, n_jobs=a.n_jobs)
    np.savetxt(a.out, p2p, fmt="%d")
    secs = time.perf_counter() - t0
    emit({"bench": "match", "impl": "pyFM", "pair": a.name, "n1": source.n_vertices, "n2": target.n_vertices,
          "k": a.k, "k_store": k_store, "schedule": a.zoomout, "seconds": secs, "seconds_to_fit": t_fit - t0,
          "seconds_fit": t_fit - t_fit0, "factr": a.factr, "pgtol": a.pgtol,
          "w_descr": 1.0, "w_lap": w_lap, "lap_mask_sum": S, "n_jobs": a.n_jobs,
          "rss_before_kb": rss0, "peak_rss_kb": _proc_status_kb("VmHWM")})


def median(xs):
    return statistics.median(xs) if xs else float("nan")


def _match_errors(a):
    from pyFM.mesh import TriMesh

    d = a.match_dir
    maps = [(lab, os.path.join(d, f"T12_{lab}.map")) for lab in ("gfm", "pyFM")]
    maps = [(lab, np.loadtxt(f, dtype=int)) for lab, f in maps if os.path.exists(f)]
    if len(maps) == 2:
        tg, tp = maps[0][1], maps[1][1]
        print(f"  point maps T12 (gfm vs pyFM, last run of each): {np.mean(tg == tp) * 100:.2f}% identical "
              f"entries ({int(np.sum(tg != tp))} of {tg.size} differ)")
    if a.vts1 and a.vts2 and a.match_target:
        v1 = np.loadtxt(a.vts1, dtype=int) - 1
        v2 = np.loadtxt(a.vts2, dtype=int) - 1
        V2 = TriMesh.load(a.match_target, area_normalize=True).vertices
        for lab, T in maps:
            e = np.linalg.norm(V2[T[v1]] - V2[v2], axis=1)
            line = (f"  {lab:5s} error vs ground truth: Euclidean (unit-area target, x100) mean {100 * e.mean():.3f}, "
                    f"median {100 * np.median(e):.3f}")
            ev = os.path.join(d, f"eval_{lab}.json")
            if os.path.exists(ev):
                g = json.load(open(ev))
                line += f"; exact geodesic (gfm-eval pair, x100) mean {_geodesic_mean(g)}"
            print(line)


def _geodesic_mean(g):
    for key in ("mean_x100",):
        if isinstance(g.get(key), (int, float)):
            return f"{g[key]:.3f}"
    return json.dumps({k: v for k, v in g.items() if isinstance(v, (int, float))})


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
    mg = [r for r in recs if r["bench"] == "match" and r["impl"] == "gfm"]
    mp = [r for r in recs if r["bench"] == "match" and r["impl"] == "pyFM"]
    if mg or mp:
        z = (mg or mp)[0]
        tg, tp = median([r["seconds"] for r in mg]), median([r["seconds"] for r in mp])
        out.append(f"| match {z.get('pair', '')} (whole pipeline) {z['schedule']} | {z['n1']}/{z['n2']} | "
                   f"{z['k']}/{z['k_store']} | {tg:.3f} | {tp:.3f} | {tp / tg:.2f} | {len(mg)}+{len(mp)} | |")
    zg = [r["seconds"] for r in recs if r["bench"] == "zoomout" and r["impl"] == "gfm"]
    zp = [r["seconds"] for r in recs if r["bench"] == "zoomout" and r["impl"] == "pyFM"]
    if zg or zp:
        z = next(r for r in recs if r["bench"] == "zoomout")
        out.append(f"| zoomout {z.get('pair', '')} {z['schedule']} | {z['n1']}/{z['n2']} | 100 | {median(zg):.3f} | "
                   f"{median(zp):.3f} | {median(zp) / median(zg):.2f} | {len(zg)}+{len(zp)} | |")
    print("\n".join(out))
    if mg or mp:
        print("\nWhole gfm-match vs pyFM (runs in order, s; peak RSS, MB):")
        for label, rs in (("gfm", mg), ("pyFM", mp)):
            if not rs:
                continue
            runs = " / ".join(f"{r['seconds']:.2f}" for r in rs)
            peak = max(r["peak_rss_kb"] for r in rs) / 1024
            extra = ""
            if label == "pyFM":
                before = median([r["rss_before_kb"] for r in rs]) / 1024
                fit = median([r["seconds_to_fit"] for r in rs])
                extra = (f"; RSS after interpreter + imports {before:.0f} MB; median time to the end of fit() "
                         f"(read, eigs, WKS, fmap) {fit:.2f} s, of it fit() "
                         f"{median([r.get('seconds_fit', float('nan')) for r in rs]):.2f} s; w_descr 1, "
                         f"w_lap {rs[0]['w_lap']:.4g} (= 1e-3 x mask sum {rs[0]['lap_mask_sum']:.4g}), "
                         f"factr {rs[0].get('factr')}, pgtol {rs[0].get('pgtol')}")
            print(f"  {label:5s} {runs}; peak RSS {peak:.0f} MB (max over runs){extra}")
        if a.match_dir:
            _match_errors(a)
    if a.zoomout_dir and any(r["bench"] == "zoomout" for r in recs):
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
    s.add_argument("--match-dir", default="")
    s.add_argument("--match-target", default="")
    m = sub.add_parser("match")
    m.add_argument("source")
    m.add_argument("target")
    m.add_argument("out")
    m.add_argument("--k", type=int, default=30)
    m.add_argument("--k-store", type=int, default=100)
    m.add_argument("--n-descr", type=int, default=100)
    m.add_argument("--lambda", dest="lam", type=float, default=1e-3)
    m.add_argument("--zoomout", default="30:100:1")
    m.add_argument("--n-jobs", type=int, default=None)
    m.add_argument("--factr", type=float, default=1e2)
    m.add_argument("--pgtol", type=float, default=1e-12)
    m.add_argument("--name", default="")
    a = ap.parse_args()
    {"eigs": cmd_eigs, "zoomout": cmd_zoomout, "match": cmd_match, "summary": cmd_summary}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
