"""The Python module gfm (docs/python.md), on shapes the toolkit makes itself.

Run by ctest (Python.Pytest, label fast) with PYTHONPATH=build/python; GFM_APP_DIR, the
tools' folder, lets the tests compare with gfm-match and train a tiny model (skipped
without it).
"""

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import gfm

APP_DIR = os.environ.get("GFM_APP_DIR", "")


def app(name):
    path = Path(APP_DIR) / name
    if not APP_DIR or not path.exists():
        pytest.skip(f"{name} not found (GFM_APP_DIR)")
    return str(path)


def inverse(perm):
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    return inv


@pytest.fixture(scope="module")
def base():
    """The synthetic families' asymmetric base shape, 642 vertices."""
    return gfm.synth_base_shape(3)


@pytest.fixture(scope="module")
def permuted(base):
    """The base shape, its vertices renumbered: new vertex j is old vertex perm[j]."""
    perm = np.random.default_rng(7).permutation(base.num_vertices)
    return gfm.permute_vertices(base, perm), perm


@pytest.fixture(scope="module")
def shapes(base, permuted):
    return gfm.Shape(base, cache=False), gfm.Shape(permuted[0], cache=False)


# ------------------------------------------------------------------ meshes


def test_numpy_mesh_equals_file_mesh(tmp_path):
    m = gfm.icosphere(2)
    V = np.ascontiguousarray(m.vertices)
    F = np.ascontiguousarray(m.faces, dtype=np.int64)
    made = gfm.Mesh(V, F)  # C-ordered arrays, int64 faces
    assert np.array_equal(made.vertices, m.vertices) and np.array_equal(made.faces, m.faces)
    assert made.num_vertices == 162 and made.num_faces == 320
    # Files written here: OFF is read in full double precision, OBJ through OpenMesh in single
    # precision (README.md, "File formats").
    off, obj = tmp_path / "sphere.off", tmp_path / "sphere.obj"
    with open(off, "w") as f:
        f.write(f"OFF\n{len(V)} {len(F)} 0\n")
        f.writelines(f"{x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V)
        f.writelines(f"3 {a} {b} {c}\n" for a, b, c in F)
    with open(obj, "w") as f:
        f.writelines(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in V)
        f.writelines(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)
    r = gfm.read_mesh(off)
    assert np.array_equal(r.vertices, made.vertices) and np.array_equal(r.faces, made.faces)
    r = gfm.read_mesh(obj)
    assert np.allclose(r.vertices, V, rtol=0, atol=1e-7) and np.array_equal(r.faces, F)
    # Mesh.write (the toolkit's writer, single precision) and back.
    for ext in ("off", "ply"):
        path = tmp_path / f"written.{ext}"
        made.write(path)
        r = gfm.read_mesh(path)
        assert np.array_equal(r.faces, m.faces) and np.allclose(r.vertices, m.vertices, rtol=0, atol=1e-6)
    assert abs(m.normalized().surface_area() - 1) < 1e-12


def test_bad_file_raises_value_error_naming_it(tmp_path):
    bad = tmp_path / "broken.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(ValueError, match="broken.off") as e:
        gfm.read_mesh(bad)
    assert isinstance(e.value, gfm.InputError)
    with pytest.raises(ValueError, match="missing.ply"):
        gfm.read_mesh(tmp_path / "missing.ply")
    with pytest.raises(ValueError, match="broken.off"):
        gfm.Shape(str(bad))
    with pytest.raises(ValueError, match="broken.off"):
        gfm.match(str(bad), str(bad))
    with pytest.raises(ValueError, match="model.gfm"):
        gfm.LearnedModel(tmp_path / "model.gfm")
    assert issubclass(gfm.NumericalError, ArithmeticError)
    assert issubclass(gfm.InputError, ValueError)


def test_bad_arrays_raise_value_error():
    m = gfm.icosphere(1)
    with pytest.raises(ValueError, match="n by 3"):
        gfm.Mesh(np.zeros((4, 2)), m.faces)
    with pytest.raises(ValueError, match="out of range"):
        gfm.Mesh(m.vertices, m.faces + 1)
    with pytest.raises(ValueError, match="integers"):
        gfm.Mesh(m.vertices, m.faces.astype(float))
    with pytest.raises(ValueError, match="unknown mass matrix type 'cubic'"):
        gfm.Shape(m, mass="cubic", cache=False)
    with pytest.raises(TypeError):
        gfm.Shape(42)
    # Two components are refused unless allowed, as the tools refuse them.
    two = gfm.Mesh(np.vstack([m.vertices, m.vertices + 3]), np.vstack([m.faces, m.faces + m.num_vertices]),
                   check=False)
    with pytest.raises(ValueError, match="component"):
        gfm.Mesh(two.vertices, two.faces)
    gfm.Mesh(two.vertices, two.faces, allow_components=True)


# ------------------------------------------------------------------ shapes


def test_sphere_spectrum_is_analytic():
    # The unit sphere's Laplacian has eigenvalues l(l+1) with multiplicities 2l+1. A Shape is
    # scaled to unit area: scale**2 brings its eigenvalues back to the sphere as given.
    s = gfm.Shape(gfm.icosphere(4), k=25, cache=False)
    assert s.k == 25 and s.num_vertices == 2562
    lam = s.eigenvalues * s.scale**2
    expected = np.concatenate([np.full(2 * l + 1, l * (l + 1.0)) for l in range(5)])
    assert abs(lam[0]) < 1e-8
    assert np.allclose(lam[1:], expected[1:], rtol=0.01), lam
    # Between the groups the gaps are wide, within them the values nearly equal.
    for l in range(1, 5):
        group = lam[l * l:(l + 1) ** 2]
        assert group.max() - group.min() < 0.01 * l * (l + 1)
    Phi, M = s.eigenvectors, s.mass
    assert np.allclose(Phi.T @ (M[:, None] * Phi), np.eye(25), atol=1e-8)
    assert abs(M.sum() - 1) < 1e-12


def test_shape_arrays_are_read_only_views(shapes):
    s = shapes[0]
    for a in (s.eigenvectors, s.eigenvalues, s.mass, s.mesh.vertices):
        assert not a.flags.writeable
        assert a.base is not None  # a view of the Shape's own memory, not a copy
    assert np.shares_memory(s.eigenvectors, s.eigenvectors)
    assert s.eigenvectors.shape == (s.num_vertices, 100)


def test_descriptors(shapes):
    s = shapes[0]
    assert s.wks().shape == (s.num_vertices, 100)
    assert s.hks(num_times=10).shape == (s.num_vertices, 10)
    F = s.descriptors("wks+hks", num_descriptors=20)
    assert F.shape == (s.num_vertices, 40)
    assert np.allclose((F**2 * s.mass[:, None]).sum(axis=0), 1)


# ------------------------------------------------------------------ matching


def test_match_recovers_a_permutation(shapes, permuted):
    s1, s2 = shapes
    inv = inverse(permuted[1])
    r = gfm.match(s1, s2, cache=False)
    assert r.T12.shape == (s1.num_vertices,)
    assert np.array_equal(r.T12, inv)  # T12[i]: the target vertex of source vertex i
    assert r.C21.shape == (80, 80) and r.C21_init.shape == (30, 30)
    T12, C21 = r
    assert np.shares_memory(T12, r.T12) and np.array_equal(C21, r.C21)
    # The errors of that map are zero; those of a random map are not.
    n = s1.num_vertices
    exact = gfm.geodesic_error(r.T12, s2, np.arange(n), inv, cache=False)
    assert exact.errors.shape == (n,) and exact.mean == 0
    lines = np.arange(0, n, 16)  # a wrong map costs a geodesic row per line: a few lines
    wrong = gfm.geodesic_error(np.random.default_rng(1).integers(0, n, n), s2, lines, inv[lines], cache=False)
    assert wrong.errors.shape == lines.shape and wrong.mean > 0.2
    heat = gfm.geodesic_error(np.roll(inv, 1), s2, np.arange(n), inv, geodesic="heat")
    assert heat.mean > 0


def test_zoomout_and_fmaps_repeat_the_pipeline(shapes):
    s1, s2 = shapes
    full = gfm.match(s1, s2)
    init = gfm.match(s1, s2, no_zoomout=True)
    assert init.C21.shape == (30, 30) and np.array_equal(init.C21, init.C21_init)
    assert np.array_equal(init.T12, gfm.pointmap_from_fmap(s1, s2, init.C21))
    z = gfm.zoomout(s1, s2, init.C21_init, schedule="20:80:1")
    assert np.array_equal(z.T12, full.T12) and np.array_equal(z.C21, full.C21)
    C = gfm.fmap_from_pointmap(s1, s2, full.T12, 40)
    assert C.shape == (40, 40)
    assert np.array_equal(gfm.pointmap_from_fmap(s1, s2, C), full.T12)
    with pytest.raises(ValueError, match="k1 = 120"):
        gfm.zoomout(s1, s2, init.C21_init, schedule="20:120:1")
    with pytest.raises(ValueError, match="ZoomOut schedule"):
        gfm.match(s1, s2, zoomout="20-80")
    with pytest.raises(ValueError, match="need a model"):
        gfm.match(s1, s2, adapt=3)


def test_match_of_files_equals_gfm_match(tmp_path):
    family = gfm.synth_family(num_shapes=2, num_test=1, base_levels=3, edge_length=0.08, num_samples=50)
    paths = []
    for name, mesh, _ in family:
        paths.append(tmp_path / f"{name}.off")
        mesh.write(paths[-1])
    out = tmp_path / "tool.map"
    subprocess.run([app("gfm-match"), *map(str, paths), str(out), "--no-cache", "-q"], check=True)
    r = gfm.match(*paths, cache=False)
    assert np.array_equal(r.T12, gfm.read_map(out))
    # A mesh in memory and a file give the same map.
    r2 = gfm.match(family[0][1], family[1][1], cache=False)
    assert np.array_equal(r2.T12, r.T12)
    # The geodesic error is gfm-eval pair's.
    vts = [v for _, _, v in family]
    e = gfm.geodesic_error(r.T12, paths[1], vts[0], vts[1], cache=False)
    assert 0 < e.mean < 0.1 and e.errors.shape == (50,)
    files = []
    for name, v in zip(("a.vts", "b.vts"), vts):
        files.append(tmp_path / name)
        files[-1].write_text("".join(f"{i + 1}\n" for i in v))
    summary = tmp_path / "eval.json"
    subprocess.run([app("gfm-eval"), "pair", "--map", str(out), "--source", str(paths[0]), "--target", str(paths[1]),
                    "--source-vts", str(files[0]), "--target-vts", str(files[1]), "--no-cache", "-q",
                    "--json", str(summary)], check=True, stdout=subprocess.DEVNULL)
    assert abs(json.loads(summary.read_text())["mean_x100"] - 100 * e.mean) < 1e-9


def test_gil_is_released_during_a_long_call(base):
    mesh = gfm.icosphere(5)
    ticks, done = [], threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.monotonic())
            time.sleep(0.002)

    t = threading.Thread(target=tick)
    t.start()
    try:
        t0 = time.monotonic()
        gfm.Shape(mesh, k=60, cache=False)
        t1 = time.monotonic()
    finally:
        done.set()
        t.join()
    assert t1 - t0 > 0.1
    inside = [x for x in ticks if t0 + 0.02 < x < t1 - 0.02]
    assert len(inside) > 5, (t1 - t0, len(ticks))


def test_threads_and_cache(tmp_path, base):
    one = gfm.Shape(base, k=40, cache_dir=str(tmp_path), threads=1)
    assert not one.basis_from_cache
    again = gfm.Shape(base, k=40, cache_dir=str(tmp_path))
    assert again.basis_from_cache
    assert np.array_equal(one.eigenvectors, again.eigenvectors)
    before = gfm.get_num_threads()
    gfm.match(one, again, threads=1, zoomout="10:30:1", k=10)
    assert gfm.get_num_threads() == before


# ------------------------------------------------------------------ a learned model


@pytest.fixture(scope="module")
def model_run(tmp_path_factory):
    """A tiny KPConv model, trained for 3 steps on five synthetic shapes by gfm-train."""
    root = tmp_path_factory.mktemp("learned")
    gfm.write_synth_dataset(root / "tiny", num_shapes=5, num_test=2, base_levels=3, edge_length=0.08,
                            num_samples=200)
    subprocess.run([app("gfm-train"), "--dataset", str(root / "tiny"), "--output", str(root / "run"),
                    "--cache-dir", str(root / "cache"), "--batch-pairs", "2", "--widths", "8,16,32",
                    "--out-features", "16", "--k", "8", "--dl", "0.08", "--threads", "2", "--epochs", "1",
                    "--val-pairs", "0", "-q"], check=True)
    return root


def test_learned_model(model_run, tmp_path):
    off = model_run / "tiny" / "off"
    a, b = off / "synth_003.off", off / "synth_004.off"
    model = gfm.LearnedModel(model_run / "run" / "model.gfm")
    assert model.k == 8 and model.backbone == "kpconv" and model.batch_norm == "shape"
    s1, s2 = gfm.Shape(a, cache=False), gfm.Shape(b, cache=False)
    F = model.vertex_features(s1)
    assert F.shape == (s1.num_vertices, 16) and np.isfinite(F).all()
    assert model.coefficients(s1).shape == (8, 16)
    # The model object and its file give the map gfm-match --model writes.
    out = tmp_path / "tool.map"
    subprocess.run([app("gfm-match"), str(a), str(b), str(out), "--model", str(model.path), "--no-cache", "-q"],
                   check=True)
    tool = gfm.read_map(out)
    r = gfm.match(s1, s2, model=model)
    assert r.C21_init.shape == (8, 8) and r.C21.shape == (100, 100)
    assert np.array_equal(r.T12, tool)
    assert np.array_equal(gfm.match(a, b, model=str(model.path), cache=False).T12, tool)
    by_features = gfm.match(s1, s2, model=model, extract="features", no_zoomout=True)
    assert by_features.T12.shape == (s1.num_vertices,)
    adapted = gfm.match(s1, s2, model=model, adapt=2, no_zoomout=True)
    before, after = adapted.adapt_losses
    assert np.isfinite(before) and np.isfinite(after)
    copy, b0, b1 = model.adapted(s1, s2, 2)
    assert (b0, b1) == (before, after) and copy.k == 8
    with pytest.raises(ValueError, match="extraction 'nearest'"):
        gfm.match(s1, s2, model=model, extract="nearest")


def test_model_calls_from_threads(model_run):
    # One call at a time per model: calls from two threads wait for each other and agree.
    model = gfm.LearnedModel(model_run / "run" / "model.gfm")
    s = gfm.Shape(model_run / "tiny" / "off" / "synth_000.off", cache=False)
    results = [None] * 4

    def run(i):
        results[i] = model.vertex_features(s)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results[1:]:
        assert np.array_equal(r, results[0])
