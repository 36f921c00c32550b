"""Runs that fail cleanly, survive interruption and resume (issue 11: MPI-safe I/O, signals,
lock file, re-runs, ``--resume``).

The CLI runs in-process (``fem_lb.cli.main`` on every rank, one shared folder), so every
case also runs under ``mpiexec -n 2``: an I/O error on rank 0 must be the same one-line
error (exit 2) on every rank, never a hang. The signal tests start a real ``fem-lb run``
process: serially (from rank 0 of an MPI session, the result broadcast) and, from a serial
session only, under ``mpiexec -n 2``.
"""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from fem_lb.cli import EXIT_BAD_INPUT, main
from fem_lb.geometry import from_meshio
from fem_lb.meshes import primitives
from fem_lb.parallel import on_root
from fem_lb.registration import register
from fem_lb.scene import load_scene
from fem_lb.simulation import Simulation
from fem_lb.simulation.rundir import CHECKPOINT_FILE, LOCK_FILE, RUN_FILES, RunDir
from fem_lb.spectra import as_spectrum, eigenpairs

from _mpi_helpers import shared_dir

COMM = MPI.COMM_WORLD
ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
#: a small bar with a twisted example (warm-started interpolation state), 2 s of gravity
SCENE = """\
[object]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.5 }
[material]
model = "stable_neo_hookean"
E = 1.0e6
nu = 0.3
rho = 1000.0
[shape_space]
m = 8
alpha = 0.5
registration = "none"
[[examples]]
generator = "cuboid_bar"
params = { length = 4.0, width = 1.0, height = 1.0, h = 0.5 }
deform = { type = "twist", angle = 90.0, axis = "x" }
[time]
h = 0.01
duration = 2.0
[gravity]
g = [0.0, 0.0, -9.81]
[[dirichlet]]
region = { box = [[-0.01, -1.0, -1.0], [0.01, 1.0, 1.0]] }
[output]
png = false
"""
#: steps.csv columns that are wall times (differ between any two runs)
TIMES = ("t_interp_ms", "t_tot_ms")
#: child processes of an MPI rank must not join the parent's MPI job
CHILD_ENV = {
    k: v
    for k, v in os.environ.items()
    if not k.startswith(("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_", "MPI_"))
}


def one_error_line(err: str, *words: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("fem-lb: error:"), lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def on_rank0(fn) -> None:
    """Rank 0 prepares a file when every rank is done with the last one; the others wait."""
    COMM.barrier()
    if COMM.rank == 0:
        fn()
    COMM.barrier()


@pytest.fixture
def work(tmp_path) -> Path:
    """A folder shared by all ranks with the scene file ``bar.toml`` in it."""
    d = shared_dir(tmp_path)
    on_rank0(lambda: (d / "bar.toml").write_text(SCENE))
    return d


def run(work: Path, out: Path, *extra: str) -> int:
    return main(["run", str(work / "bar.toml"), "--out", str(out), *extra])


def csv_rows(path: Path) -> list[dict]:
    COMM.barrier()
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in TIMES} for row in csv.DictReader(fh)]


def read_summary(out: Path) -> dict:
    COMM.barrier()
    return json.loads((out / "summary.json").read_text())


# ------------------------------------------------------------------ rank 0 does, all learn
@pytest.mark.parametrize(
    ("raised", "elsewhere"),
    [
        (OSError, OSError),
        (FileNotFoundError, OSError),
        (ValueError, ValueError),
        (KeyError, RuntimeError),
    ],  # fmt: skip
)
def test_on_root_raises_rank0_error_on_every_rank(raised, elsewhere):
    """Rank 0's exception (the original there) is the same message on every rank, and the
    next collective is reached by all (no hang)."""

    def fail():
        raise raised("disk\n full")

    expected = raised if COMM.rank == 0 else elsewhere
    with pytest.raises(expected) as info:
        on_root(COMM, fail)
    assert "disk" in str(info.value)
    assert COMM.allreduce(1) == COMM.size
    assert on_root(COMM, lambda: 42, share=True) == 42
    assert on_root(COMM, lambda: 42) == (42 if COMM.rank == 0 else None)


# ------------------------------------------------------------------ I/O errors: one line, exit 2
def test_run_into_unwritable_out_is_one_line(work, capsys):
    """``--out`` below a file: every rank exits 2 with one line naming the folder."""
    on_rank0(lambda: (work / "file").write_text("x"))
    assert run(work, work / "file" / "out", "--steps", "2") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, "file/out")


@pytest.mark.parametrize("name", ["steps.csv", "summary.json"])
def test_run_file_name_taken_by_a_folder(work, capsys, name):
    """``steps.csv`` or ``summary.json`` being a folder: refused before step 1 on every rank
    (it used to hang ``mpiexec -n 2``); the lock is released, so the next run works."""
    out = work / "out"
    on_rank0(lambda: (out / name).mkdir(parents=True))
    assert run(work, out, "--steps", "2") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, name, "is a folder")
    assert not (out / LOCK_FILE).exists()
    on_rank0(lambda: (out / name).rmdir())
    assert run(work, out, "--steps", "2") == 0
    assert read_summary(out)["steps"] == 2


@pytest.fixture(scope="module")
def sphere_obj(tmp_path_factory) -> Path:
    base = shared_dir(tmp_path_factory.mktemp("rel_sphere"))
    import meshio

    on_rank0(lambda: meshio.write(base / "sphere.obj", primitives.sphere(h=0.5)))
    return base / "sphere.obj"


def test_eigs_unwritable_out_and_json(sphere_obj, tmp_path, capsys):
    """``eigs --out`` below a file is refused before the solve; ``--json`` naming a folder
    fails on every rank with one line (exit 2)."""
    d = shared_dir(tmp_path)
    on_rank0(lambda: (d / "file").write_text("x"))
    assert main(["eigs", str(sphere_obj), "-k", "3", "--out", str(d / "file" / "o")]) == 2
    one_error_line(capsys.readouterr().err, "file/o")
    on_rank0(lambda: (d / "adir").mkdir())
    assert main(["eigs", str(sphere_obj), "-k", "3", "--json", str(d / "adir")]) == 2
    one_error_line(capsys.readouterr().err, "adir")


# ------------------------------------------------------------------ registration cache
def test_corrupt_registration_cache_is_a_miss_and_rewritten(tmp_path, caplog):
    """A truncated cache file: one warning, recomputed (same rotation), rewritten, and read
    from the cache by the next call (it used to hang MPI / give a BadZipFile traceback)."""
    cache = shared_dir(tmp_path)
    surface = from_meshio(primitives.icosphere(subdivisions=2), name="icosphere(2)")
    spec = eigenpairs(surface, 8, complete_clusters=True)
    flipped = as_spectrum(spec.eigenvalues, -spec.eigenvectors)
    regions = [(np.arange(i, surface.n_vertices, 7), np.arange(i, surface.n_vertices, 7))
               for i in range(7)]  # fmt: skip
    first = register(surface, spec, surface, flipped, regions, cache_dir=cache)
    path = Path(first.cache_file)
    good = COMM.bcast(path.read_bytes() if COMM.rank == 0 else None, root=0)
    on_rank0(lambda: path.write_bytes(good[: len(good) // 2]))
    with caplog.at_level("WARNING", logger="fem_lb"):
        again = register(surface, spec, surface, flipped, regions, cache_dir=cache)
    assert not again.from_cache
    assert np.array_equal(again.rotation, first.rotation)
    if COMM.rank == 0:
        assert any("unreadable" in r.getMessage() for r in caplog.records), caplog.text
        assert len(path.read_bytes()) == len(good)
    third = register(surface, spec, surface, flipped, regions, cache_dir=cache)
    assert third.from_cache and np.array_equal(third.rotation, first.rotation)


# ------------------------------------------------------------------ lock file
def test_second_run_into_a_locked_folder_is_refused(work, capsys):
    """A live lock (this process, this host) refuses the run in one line and is kept."""
    out = work / "out"
    lock = COMM.bcast({"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
    pid = lock["pid"]
    on_rank0(lambda: (out.mkdir(), (out / LOCK_FILE).write_text(json.dumps(lock))))
    assert run(work, out, "--steps", "2") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, "another fem-lb run", f"pid {pid}")
    COMM.barrier()
    assert json.loads((out / LOCK_FILE).read_text()) == lock
    assert not (out / "summary.json").exists()
    lock["host"] = "elsewhere.example"
    on_rank0(lambda: (out / LOCK_FILE).write_text(json.dumps(lock)))
    assert run(work, out, "--steps", "2") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, "host elsewhere.example", LOCK_FILE)


def test_stale_lock_is_taken_over(work, caplog):
    """A lock whose pid is gone (a killed run): a warning, the run goes on, no lock after."""
    out = work / "out"

    def stale():
        dead = subprocess.Popen(["true"])
        dead.wait()  # its pid is free now
        out.mkdir()
        lock = {"pid": dead.pid, "host": socket.gethostname(), "started": 0.0}
        (out / LOCK_FILE).write_text(json.dumps(lock))

    on_rank0(stale)
    with caplog.at_level("WARNING", logger="fem_lb"):
        assert run(work, out, "--steps", "2") == 0
    if COMM.rank == 0:
        assert any("stale lock" in r.getMessage() for r in caplog.records), caplog.text
    assert read_summary(out)["steps"] == 2
    assert not (out / LOCK_FILE).exists()


# ------------------------------------------------------------------ re-runs never mix
def test_rerun_replaces_every_file_of_the_last_run(work):
    """Old files of every name a run writes: a fresh run removes them all at its start (a
    run without PNG leaves no old frames.png); ``fresh=False`` (resume) keeps them."""
    out = work / "out"

    def old():
        out.mkdir()
        for name in RUN_FILES:
            if name.endswith(".bp"):
                (out / name).mkdir()
                (out / name / "data.0").write_text("old")
            else:
                (out / name).write_text("old")

    on_rank0(old)
    kept = RunDir(out, COMM)
    kept.acquire(fresh=False)
    kept.release()
    COMM.barrier()
    assert all((out / n).exists() for n in RUN_FILES)
    COMM.barrier()  # before rank 0 clears them
    assert run(work, out, "--steps", "2") == 0
    COMM.barrier()
    assert not (out / "frames.png").exists()
    assert not (out / "displacement.bp" / "data.0").read_bytes().startswith(b"old")
    assert (out / "steps.csv").read_text().startswith("step,")
    assert read_summary(out)["steps"] == 2
    assert (out / CHECKPOINT_FILE).read_bytes()[:2] == b"PK"


# ------------------------------------------------------------------ resume
def final_state(out: Path) -> dict[str, np.ndarray]:
    COMM.barrier()
    with np.load(out / CHECKPOINT_FILE) as z:
        return {k: z[k] for k in z.files if k != "meta"}


def test_resume_continues_the_same_trajectory(work):
    """6 steps in one run against 3 steps and a resumed 3: the same final displacement,
    velocity, interpolation warm state and steps.csv rows (bitwise serially; under MPI to
    the run-to-run round-off of the parallel direct solver)."""
    a, b = work / "a", work / "b"
    assert run(work, a, "--steps", "6", "--checkpoint-every", "3") == 0
    assert run(work, b, "--steps", "3", "--checkpoint-every", "3") == 0
    assert run(work, b, "--steps", "6", "--checkpoint-every", "3", "--resume") == 0
    ref, got = final_state(a), final_state(b)
    assert sorted(ref) == sorted(got)
    assert any(k.startswith("warm/") for k in ref)
    u = ref["u_n"]
    assert np.abs(u).max() > 1e-4  # the bar has moved
    for key in ref:
        if COMM.size == 1:
            np.testing.assert_array_equal(got[key], ref[key], err_msg=key)
        else:
            scale = max(np.abs(ref[key]).max(), 1e-300)
            assert np.abs(got[key] - ref[key]).max() <= 1e-6 * scale, key
    assert csv_rows(b / "steps.csv") == csv_rows(a / "steps.csv")
    summary = read_summary(b)
    assert summary["resumed_from"] == 3 and summary["steps"] == 3


def test_resume_refuses_another_scene_or_rank_count(work, capsys):
    out = work / "out"
    assert run(work, out, "--resume") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, "no checkpoint")
    assert run(work, out, "--steps", "1") == 0
    capsys.readouterr()
    ckpt = out / CHECKPOINT_FILE

    def forge():
        with np.load(ckpt) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data["meta"]))
        meta["ranks"] = COMM.size + 3
        data["meta"] = np.array(json.dumps(meta))
        np.savez(ckpt, **data)

    on_rank0(forge)
    assert run(work, out, "--resume") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, f"{COMM.size + 3} MPI rank(s)")
    assert run(work, out, "--steps", "1") == 0
    capsys.readouterr()
    on_rank0(lambda: (work / "bar.toml").write_text(SCENE + "# edited\n"))
    assert run(work, out, "--resume") == EXIT_BAD_INPUT
    one_error_line(capsys.readouterr().err, "another scene file")


# ------------------------------------------------------------------ signals
def test_signal_on_one_rank_stops_every_rank_after_the_same_step(work, monkeypatch):
    """In-process: rank 0 alone receives SIGTERM during step 2; the allreduced flag stops
    every rank after step 2, the summary says so, and the handlers are restored."""
    sim = Simulation(load_scene(work / "bar.toml"), COMM, cache_dir=False, progress=False)
    real_step, calls = sim.body.step, []

    def step(h):
        calls.append(h)
        stats = real_step(h)
        if len(calls) == 2 and COMM.rank == 0:
            os.kill(os.getpid(), signal.SIGTERM)
        return stats

    monkeypatch.setattr(sim.body, "step", step)
    before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    summary = sim.run(steps=50, out_dir=work / "out")
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    assert summary.steps == 2 and len(calls) == 2
    assert summary.interrupted and summary.signal == "SIGTERM"
    data = read_summary(work / "out")
    assert data["interrupted"] is True and data["steps"] == 2
    assert [int(r["step"]) for r in csv_rows(work / "out" / "steps.csv")] == [1, 2]


def bp_closed(bp: Path) -> bool:
    """The ADIOS2 BP4 index says no writer is active (byte 38 of ``md.idx``), so a
    streaming reader sees the end of the file."""
    head = (bp / "md.idx").read_bytes()[:64]
    return head[:8] == b"ADIOS-BP" and head[38] == 0


VARIANTS = [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGTERM, True)]


def interrupt_runs(work: Path, variants: list[tuple[signal.Signals, bool]]) -> dict:
    """Start one ``fem-lb run`` per variant ``(signal, under mpiexec -n 2)``, all at once;
    send each its signal after its first step is logged; what happened, per variant."""
    procs = {}
    for sig, mpi in variants:
        out = work / f"sig-{sig.name}-{'mpi' if mpi else 'serial'}"
        cmd = [str(BIN / "fem-lb"), "run", str(work / "bar.toml"), "--out", str(out)]
        cmd += ["--steps", "100000"]
        if mpi:
            cmd = [str(BIN / "mpiexec"), "-n", "2", *cmd]
        procs[sig, mpi] = (out, subprocess.Popen(cmd, env=CHILD_ENV, stderr=subprocess.PIPE))
    deadline = time.monotonic() + 180
    results = {}
    try:
        waiting = dict(procs)
        while waiting and time.monotonic() < deadline:
            for (sig, mpi), (out, proc) in list(waiting.items()):
                log = out / "steps.csv"
                if proc.poll() is not None or (
                    log.is_file() and len(log.read_text().splitlines()) >= 2
                ):
                    proc.send_signal(sig)
                    del waiting[sig, mpi]
            time.sleep(0.05)
        for key, (out, proc) in procs.items():
            _, err = proc.communicate(timeout=max(deadline - time.monotonic(), 1.0) + 60)
            results[key] = outcome(out, proc.returncode, err.decode())
    finally:
        for _, proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return results


def outcome(out: Path, code: int, err: str) -> dict:
    if not (out / "summary.json").is_file():
        return {"error": f"no summary.json; exit {code}: {err[-2000:]}"}
    summary = json.loads((out / "summary.json").read_text())
    return {
        "code": code,
        "err": err,
        "interrupted": summary["interrupted"],
        "signal": summary["signal"],
        "steps": summary["steps"],
        "bp_closed": bp_closed(out / "displacement.bp"),
        "lock": (out / LOCK_FILE).exists(),
        "checkpoint": (out / CHECKPOINT_FILE).is_file(),
    }


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> dict:
    """The signal runs of :data:`VARIANTS` (rank 0 runs them, every rank gets the result;
    an MPI session runs no ``mpiexec`` child: its variant is the serial one)."""
    work = shared_dir(tmp_path_factory.mktemp("signals"))
    res = None
    if COMM.rank == 0:
        (work / "bar.toml").write_text(SCENE)
        variants = sorted({(sig, mpi and COMM.size == 1) for sig, mpi in VARIANTS})
        try:
            res = interrupt_runs(work, variants)
        except Exception as exc:  # noqa: BLE001 - reported on every rank
            res = {"error": repr(exc)}
    return COMM.bcast(res, root=0)


@pytest.mark.parametrize(("sig", "mpi"), VARIANTS)
def test_signal_stops_at_a_step_boundary(interrupted, sig, mpi):
    """SIGINT/SIGTERM: exit 130/143, one line, summary.json with ``interrupted``, the VTX
    file closed, a checkpoint, no lock. The ``mpiexec -n 2`` child only from a serial
    session; an MPI session runs the serial child on rank 0 and broadcasts the result."""
    assert "error" not in interrupted, interrupted
    res = interrupted[sig, mpi and COMM.size == 1]
    assert "error" not in res, res
    assert res["code"] == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], res
    lines = [ln for ln in res["err"].splitlines() if ln.strip()]
    assert len(lines) == 1 and f"interrupted by {sig.name}" in lines[0], res["err"]
    assert "Traceback" not in res["err"] and "PETSc" not in res["err"]
    assert res["interrupted"] and res["signal"] == sig.name and res["steps"] >= 1
    assert res["bp_closed"] and res["checkpoint"] and not res["lock"]
