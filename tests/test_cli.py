"""The ``fem-lb`` command line, run in-process (``fem_lb.cli.main``) so that it also runs
under ``mpiexec -n 2``: every rank calls ``main`` with the same arguments, rank 0 writes the
JSON, and the files are read after a barrier. Output paths are rank 0's and broadcast
(the VTX writer is collective and needs one path on every rank).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb.cli import EXIT_BAD_INPUT, main
from fem_lb.geometry import MeshError, read_surface
from fem_lb.meshes import primitives
from fem_lb.spectra import eigenpairs

from _mpi_helpers import assert_same_eigenspaces, rank_dir, shared_dir

COMM = MPI.COMM_WORLD
K = 8  # the l = 1 (3) and l = 2 (5) multiplets of the sphere


def read_json(path: Path) -> dict:
    COMM.barrier()  # rank 0 wrote it
    return json.loads(path.read_text())


def assert_one_error_line(err: str, *names: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("fem-lb: error:"), line
    assert "Traceback" not in err
    for name in names:
        assert name in line, line
    return line


@pytest.fixture(scope="module")
def sphere_file(tmp_path_factory):
    """A small sphere OBJ (rank 0 writes it; one path on every rank) and its surface."""
    base = tmp_path_factory.mktemp(f"cli_mesh_rank{COMM.rank}")
    path = shared_dir(base) / "sphere.obj"
    if COMM.rank == 0:
        meshio.write(path, primitives.sphere(h=0.4))
    COMM.barrier()
    return path, read_surface(path)


@pytest.fixture
def out_dir(tmp_path):
    return shared_dir(tmp_path)


# --- eigs ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("flags", "degree", "lumped"),
    [([], 1, False), (["--degree", "2"], 2, False), (["--lumped"], 1, True)],
    ids=["P1", "P2", "lumped"],
)
def test_eigs_json(sphere_file, out_dir, flags, degree, lumped):
    mesh, surface = sphere_file
    js = out_dir / "eigs.json"
    assert main(["eigs", str(mesh), "-k", str(K), "--json", str(js), *flags]) == 0
    data = read_json(js)
    assert {"eigenvalues", "components", "n_vertices", "degree", "seconds"} <= set(data)
    lam = np.array(data["eigenvalues"])
    assert lam.shape == (K,)
    assert np.all(lam > 1e-6) and np.all(np.diff(lam) >= 0)
    assert data["components"] == 1
    assert data["n_vertices"] == surface.n_vertices
    assert data["degree"] == degree
    assert data["lumped"] is lumped
    assert data["seconds"] > 0
    assert data["mesh"] == str(mesh)
    ref = eigenpairs(surface, K, degree=degree, lumped=lumped)
    assert np.max(np.abs(lam - ref.eigenvalues) / ref.eigenvalues) < 1e-10
    # l = 1, 2 on the unit sphere: 2 and 6 to within the discretisation error
    assert np.allclose(lam, [2] * 3 + [6] * 5, rtol=0.15)


def test_eigs_out_writes_bp_and_npz(sphere_file, out_dir):
    mesh, surface = sphere_file
    res = out_dir / "res"
    js = out_dir / "eigs.json"
    assert main(["eigs", str(mesh), "-k", str(K), "--out", str(res), "--json", str(js)]) == 0
    data = read_json(js)
    bp, npz = res / "sphere.bp", res / "sphere.npz"
    assert bp.is_dir() and any(bp.iterdir())
    assert sorted(data["files"]) == sorted([str(bp), str(npz)])
    with np.load(npz) as f:
        lam, phi = f["eigenvalues"], f["eigenvectors"]
        np.testing.assert_array_equal(f["points"], surface.vertices)
        np.testing.assert_array_equal(f["triangles"], surface.corner_triangles)
    assert phi.shape == (surface.n_vertices, K)
    ref = eigenpairs(surface, K)
    assert np.max(np.abs(lam - ref.eigenvalues) / ref.eigenvalues) < 1e-10
    assert_same_eigenspaces(phi, ref.eigenvectors, ref.eigenvalues)


def test_eigs_json_to_stdout(sphere_file, capsys):
    mesh, surface = sphere_file
    assert main(["eigs", str(mesh), "-k", "3", "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    if COMM.rank == 0:
        data = json.loads(out)
        assert len(data["eigenvalues"]) == 3
        assert data["n_vertices"] == surface.n_vertices
    else:
        assert out == ""


def test_eigs_plain_summary(sphere_file, capsys):
    mesh, surface = sphere_file
    assert main(["eigs", str(mesh), "-k", "3"]) == 0
    out, _ = capsys.readouterr()
    if COMM.rank == 0:
        assert f"{surface.n_vertices} vertices" in out and "eigenvalues:" in out


# --- bad input ------------------------------------------------------------------------------


def _bad_files(d: Path) -> dict[str, Path]:
    nan = np.array([[0.0, 0, 0], [1, 0, 0], [0, np.nan, 0], [0, 0, 1]])
    tri = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    files = {
        "missing": d / "missing.obj",
        "nan": d / "nan.obj",
        "corrupt": d / "corrupt.vtu",
        "tiny": d / "tetrahedron.off",
    }
    meshio.write(files["nan"], meshio.Mesh(nan, [("triangle", tri)]))
    files["corrupt"].write_bytes(b"<?xml version='1.0'?>\n<VTKFile garbage \x00\xff")
    meshio.write(files["tiny"], meshio.Mesh(np.nan_to_num(nan, nan=1.0), [("triangle", tri)]))
    return files


@pytest.mark.parametrize(
    ("which", "k", "words"),
    [
        ("missing", 3, ["no such file"]),
        ("nan", 3, ["non-finite"]),
        ("corrupt", 3, ["cannot read mesh"]),
        ("tiny", 4, ["degrees of freedom"]),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, capsys, which, k, words):
    path = _bad_files(rank_dir(tmp_path))[which]
    capsys.readouterr()
    assert main(["eigs", str(path), "-k", str(k)]) == EXIT_BAD_INPUT == 2
    out, err = capsys.readouterr()
    assert out == ""
    line = assert_one_error_line(err, str(path))
    for word in words:
        assert word in line
    with pytest.raises(MeshError, match=words[0]):
        main(["--debug", "eigs", str(path), "-k", str(k)])


def test_missing_file_subprocess(tmp_path, capsys):
    """In-process on every rank; the real process (exit status 2, one line) on one process
    only: a child of an MPI rank must not start MPI under the parent's launcher."""
    d = rank_dir(tmp_path)
    assert main(["eigs", str(d / "missing.obj"), "-k", "3"]) == 2
    assert_one_error_line(capsys.readouterr().err, "missing.obj")
    if COMM.size > 1:
        return
    commands = [[sys.executable, "-m", "fem_lb.cli"]]
    script = Path(sys.executable).with_name("fem-lb")
    if script.exists():
        commands.append([str(script)])
    # a singleton MPI process even if pytest itself was started by a launcher (mpiexec -n 1)
    env = {
        key: val
        for key, val in os.environ.items()
        if not key.startswith(("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_"))
    }
    for cmd in commands:
        proc = subprocess.run(
            [*cmd, "eigs", "missing.obj", "-k", "3"],
            cwd=d,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 2, (cmd, proc.stderr)
        assert proc.stdout == ""
        assert_one_error_line(proc.stderr, "missing.obj", "no such file")


# --- PETSc options ------------------------------------------------------------------------


def test_petsc_options_pass_through(sphere_file, out_dir, capfd):
    """Unknown '-' arguments reach PETSc and beat the library defaults; the library's own
    defaults are removed again, only the command-line extras stay (by design)."""
    mesh, _ = sphere_file
    opts = PETSc.Options()
    before = opts.getAll()
    extras = {"fem_lb_eps_eps_tol": "1e-8", "fem_lb_eps_eps_view": None}
    js = out_dir / "opts.json"
    capfd.readouterr()
    argv = ["eigs", str(mesh), "-k", "4", "-fem_lb_eps_eps_tol", "1e-8", "-fem_lb_eps_eps_view"]
    try:
        rc = main([*argv, "--json", str(js)])
        after = opts.getAll()
    finally:
        for key in extras:
            opts.delValue(key)
    assert rc == 0
    data = read_json(js)
    assert len(data["eigenvalues"]) == 4
    changed = {key: val for key, val in after.items() if before.get(key, ...) != val}
    assert changed == extras  # nothing else that fem-lb set is left behind
    assert opts.getAll() == before
    out = capfd.readouterr().out
    if COMM.rank == 0:  # -eps_view ran with the command line's tolerance
        assert "EPS Object: (fem_lb_eps_)" in out
        assert "tolerance: 1e-08" in out


def test_bad_petsc_option_is_one_line(sphere_file, capsys):
    """A bad PETSc option value is bad input too: exit status 2, one line, no traceback."""
    mesh, _ = sphere_file
    opts = PETSc.Options()
    before = opts.getAll()
    try:
        rc = main(["eigs", str(mesh), "-k", "4", "-fem_lb_eps_eps_type", "no_such_type"])
    finally:
        opts.delValue("fem_lb_eps_eps_type")
    assert opts.getAll() == before
    assert rc == 2
    line = assert_one_error_line(capsys.readouterr().err, "no_such_type")
    assert "PETSc" in line


def test_library_leaves_options_database_alone(sphere_file):
    """eigenpairs (no CLI) leaves PETSc's options exactly as it found them, also with
    caller options, at degree 2, and when the solve raises."""
    _, surface = sphere_file
    opts = PETSc.Options()
    opts.setValue("unrelated_user_option", "42")
    try:
        before = opts.getAll()
        eigenpairs(surface, 4)
        assert opts.getAll() == before
        eigenpairs(surface, 4, degree=2, options={"eps_tol": 1e-9, "eps_ncv": 40})
        assert opts.getAll() == before
        with pytest.raises(MeshError):
            eigenpairs(surface, surface.n_vertices)
        assert opts.getAll() == before
        # fails inside the options context (petsc4py: PETSc.Error, or a SystemError from it)
        with pytest.raises((RuntimeError, SystemError)):
            eigenpairs(surface, 4, options={"eps_type": "no_such_type"})
        assert opts.getAll() == before
        assert not [key for key in opts.getAll() if key.startswith("fem_lb_")]
    finally:
        opts.delValue("unrelated_user_option")


# --- demo ---------------------------------------------------------------------------------


def test_demo_writes_outputs(out_dir):
    """``fem-lb demo`` (``make demo``), shortened to 30 of its 300 steps: the same outputs."""
    demo = out_dir / "demo"
    assert main(["demo", "--out", str(demo), "--steps", "30"]) == 0
    COMM.barrier()
    png = demo / "bar_eigenfunctions.png"
    assert png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (demo / "bar.bp").is_dir() and any((demo / "bar.bp").iterdir())
    data = json.loads((demo / "bar.json").read_text())
    lam = np.array(data["eigenvalues"])
    assert lam.shape == (6,) and np.all(lam > 0) and np.all(np.diff(lam) >= 0)
    with np.load(demo / "bar.npz") as f:
        assert f["eigenvectors"].shape == (data["n_vertices"], 6)
        np.testing.assert_array_equal(f["eigenvalues"], lam)


# --- bench --------------------------------------------------------------------------------


def test_bench_rates_json(tmp_path):
    """``fem-lb bench rates``: the rows of ``bench/rates.py`` as JSON, with the machine
    record; every asserted rate is met (the cases of ``tests/test_spectra.py``)."""
    path = shared_dir(tmp_path) / "rates.json"
    assert main(["bench", "rates", "--json", str(path)]) == 0
    data = read_json(path)
    assert {"cpu", "cores", "python", "dolfinx", "petsc", "slepc", "date"} <= set(data["machine"])
    assert len(data["rows"]) == 7
    for row in data["rows"]:
        assert len(row["errors"]) == len(row["sizes"]) >= 2
        if row["minimum"] is not None:
            assert row["rate"] >= row["minimum"], row
    assert 0 < data["hemisphere_error"] < 1e-3


def test_bench_step_worker_entry():
    """The step benchmark's worker runs as ``python -m fem_lb.bench.step`` and knows the
    benchmark scenes (a real process on one process only, as above)."""
    if COMM.size > 1:
        return
    launcher = ("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_")
    env = {key: val for key, val in os.environ.items() if not key.startswith(launcher)}
    cmd = [sys.executable, "-m", "fem_lb.bench.step", "--help"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in ("bar", "bar4k", "bar50k", "bar50k_linear", "bar_noex", "cylinder8k"):
        assert name in proc.stdout


def test_misspelt_option_is_refused_before_the_run(tmp_path, capsys):
    """``--stpes 3 --ouput DIR`` used to run the scene's 400 steps into its own folder; a
    ``--long`` option fem-lb does not know is now one error line before anything runs."""
    scene = Path(__file__).resolve().parents[1] / "scenes" / "bar_twist.toml"
    out = rank_dir(tmp_path) / "out"
    code = main(["run", str(scene), "--stpes", "3", "--ouput", str(out)])
    assert code == 2
    line = assert_one_error_line(capsys.readouterr().err, "--stpes")
    assert "did you mean --steps?" in line
    assert not out.exists()
    assert main(["eigs", "x.obj", "-k", "3", "--lumpd"]) == 2
    assert "did you mean --lumped?" in capsys.readouterr().err


def test_unused_petsc_option_is_refused_at_set_up(tmp_path, capsys):
    """A ``-fem_lb_*`` option no solver reads (misspelt, or for a solver the run does not
    use) ends the run after its first step with one line, not silently after all of them;
    an option that is read runs."""
    scene = Path(__file__).resolve().parents[1] / "scenes" / "bar_gravity.toml"
    out = shared_dir(tmp_path) / "out"
    opts = PETSc.Options()
    before = opts.getAll()
    try:
        code = main(["run", str(scene), "--steps", "5", "--out", str(out),
                     "-fem_lb_snes_snes_max_itz", "7"])  # fmt: skip
    finally:
        opts.delValue("fem_lb_snes_snes_max_itz")
    assert code == 2
    line = assert_one_error_line(capsys.readouterr().err, "-fem_lb_snes_snes_max_itz")
    assert "did you mean -fem_lb_snes_snes_max_it?" in line and "not used" in line
    assert read_json(out / "summary.json")["steps"] == 1  # stopped after the set-up step
    assert opts.getAll() == before
    try:
        code = main(["run", str(scene), "--steps", "2", "--out", str(out),
                     "-fem_lb_snes_snes_max_it", "7"])  # fmt: skip
    finally:
        opts.delValue("fem_lb_snes_snes_max_it")
    assert code == 0
    assert read_json(out / "summary.json")["steps"] == 2
