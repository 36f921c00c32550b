"""Command line: ``fem-lb eigs | run | demo | mesh | bench``.

Arguments that the parser does not know and that start with ``-`` are handed to PETSc
as command-line options (e.g. ``-fem_lb_eps_eps_view``); they beat library defaults.
Bad input ends with one line on standard error and exit status 2 (``--debug`` shows
the traceback).
"""

from __future__ import annotations

import argparse
import difflib
import logging
import signal
import sys
import time
from pathlib import Path

import meshio
import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from fem_lb import io
from fem_lb.bench.common import machine
from fem_lb.bench.kernels import KERNELS, run_kernel
from fem_lb.body import SNES_PREFIX
from fem_lb.geometry import from_meshio, read_surface
from fem_lb.meshes.bars import cuboid_bar
from fem_lb.parallel import on_root, unused_options
from fem_lb.render import render_fields
from fem_lb.scene import SOLVER_OPTIONS, load_scene
from fem_lb.simulation import Simulation, demo_scene
from fem_lb.simulation.interrupt import EXIT_STATUS, StopRequest
from fem_lb.spectra import LaplaceBeltrami

EXIT_BAD_INPUT = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fem-lb",
        description="Example-based elastic materials in Laplace-Beltrami shape space.",
        epilog="Unknown options starting with '-' go to PETSc, e.g. -fem_lb_eps_eps_view.",
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("-v", "--verbose", action="store_true", help="log progress (rank 0)")
    sub = p.add_subparsers(dest="command", required=True)

    e = sub.add_parser("eigs", help="Laplace-Beltrami eigenpairs of a surface mesh")
    e.add_argument("mesh", help="surface (OBJ, OFF, STL, PLY, VTK/VTU, MSH) or tet mesh")
    e.add_argument("-k", type=int, required=True, help="number of nonzero eigenpairs")
    e.add_argument("--degree", type=int, default=1, choices=(1, 2, 3))
    e.add_argument("--lumped", action="store_true", help="lumped mass (paper Eq. 5)")
    e.add_argument(
        "--complete-clusters",
        action="store_true",
        help="extend k so that the last eigenvalue cluster is whole",
    )
    e.add_argument("--json", metavar="PATH", help="write a JSON summary ('-' = stdout)")
    e.add_argument("--out", metavar="DIR", help="write eigenfunctions (VTX .bp and .npz)")
    e.add_argument("--png", metavar="PATH", help="render the first eigenfunctions")

    r = sub.add_parser("run", help="simulate a scene file (TOML, see fem_lb.scene)")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--out", metavar="DIR", help="output directory (default: the scene's)")
    r.add_argument("--steps", type=int, help="number of steps (default: the scene's)")
    r.add_argument(
        "--resume", action="store_true", help="continue from the output folder's checkpoint"
    )
    r.add_argument(
        "--checkpoint-every",
        type=int,
        metavar="N",
        help="steps between checkpoints (default: the scene's [output] checkpoint_every)",
    )

    d = sub.add_parser(
        "demo", help="the built-in demo: paper Fig. 6 bar with a twisted example, and its LB"
    )
    d.add_argument("--out", metavar="DIR", default="out/demo")
    d.add_argument("-k", type=int, default=6)
    d.add_argument("--steps", type=int, default=None, help=argparse.SUPPRESS)

    m = sub.add_parser("mesh", help="tetrahedralize a triangle surface (as [object] mesh does)")
    m.add_argument("input", help="surface (OBJ, STL, PLY, OFF, VTK/VTU, MSH)")
    m.add_argument("output", help="tet mesh to write (.msh or .vtu)")
    m.add_argument("--h", type=float, default=None, help="target edge length")
    m.add_argument("--quality", default="default", choices=("fast", "default", "high"))
    m.add_argument("--mesher", default="auto", choices=("auto", "gmsh", "tetwild"))
    m.add_argument("--cache", metavar="DIR", help="tet cache (default ~/.cache/fem-lb/tets)")
    m.add_argument("--no-cache", action="store_true", help="mesh again, store nothing")
    m.add_argument("--json", metavar="PATH", help="write the report as JSON ('-' = stdout)")

    b = sub.add_parser("bench", help="benchmarks")
    b.add_argument("which", choices=KERNELS)
    b.add_argument("--json", metavar="PATH", default="-")
    b.add_argument("--quick", action="store_true", help="smallest sizes only")
    b.add_argument("--repeat", type=int, default=None, help="default 3 (spectra), 20 (interp)")
    return p


def _fem_lb_options(parser: argparse.ArgumentParser) -> list[str]:
    """Every ``--long`` option of the command line and its sub-commands."""
    out = []
    for action in parser._actions:  # argparse keeps them here (documented in its source)
        out += [o for o in action.option_strings if o.startswith("--")]
        for sub in getattr(action, "choices", None) or {}:
            if isinstance(action.choices, dict):
                out += _fem_lb_options(action.choices[sub])
    return sorted(set(out))


def _check_unknown(extra: list[str], parser: argparse.ArgumentParser) -> None:
    """A ``--long`` argument argparse did not know is a typo of fem-lb's (PETSc's options
    take one dash): refused before anything runs, with the option it most resembles."""
    for arg in extra:
        if arg.startswith("--"):
            name = arg.split("=")[0]
            close = difflib.get_close_matches(name, _fem_lb_options(parser), n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            raise ValueError(f"unknown option {name}{hint} (PETSc options take one dash)")


def _insert_petsc_options(extra: list[str]) -> None:
    if not extra:
        return
    bad = [a for a in extra if not a.startswith("-") and not _is_value(a, extra)]
    if bad:
        raise ValueError(f"unexpected argument(s): {' '.join(bad)}")

    PETSc.Options().insertString(" ".join(extra))


def check_options_used(extra: list[str]) -> None:
    """Refuse ``-fem_lb_*`` command-line options no solver of this run has read, once the
    set-up and the first solve are done (misspelt, or for a solver the run does not use),
    with the ``[solver]`` key it most resembles.

    Raises:
        ValueError: One line naming the options.
    """
    unused = unused_options(extra)
    if not unused:
        return
    hints = []
    for name in unused:
        key = name.removeprefix("-" + SNES_PREFIX)
        close = difflib.get_close_matches(key, SOLVER_OPTIONS, n=1) if key != name else []
        known = close and close[0] != key
        hints.append(f"{name} (did you mean -{SNES_PREFIX}{close[0]}?)" if known else name)
        PETSc.Options().delValue(name[1:])  # refused here: PETSc need not warn at exit
    raise ValueError(
        f"PETSc option(s) {', '.join(hints)} not used by any solver of this run: misspelt, "
        "or for a solver this run does not use"
    )


def _is_value(arg: str, args: list[str]) -> bool:
    i = args.index(arg)
    return i > 0 and args[i - 1].startswith("-")


def cmd_eigs(args) -> int:
    """``fem-lb eigs``."""

    comm = MPI.COMM_WORLD
    if args.out:  # an unwritable folder is refused before the solve
        io.make_dir(comm, args.out)
    t0 = time.perf_counter()
    surface = read_surface(args.mesh)
    lb = LaplaceBeltrami(surface, comm, degree=args.degree, lumped=args.lumped)
    spec = lb.solve(args.k, complete_clusters=args.complete_clusters)
    check_options_used(args.petsc)
    spec.seconds = time.perf_counter() - t0
    summary = {"mesh": str(args.mesh), **spec.to_json()}
    if args.out:
        paths = io.write_eigenfunctions(lb, spec, args.out, stem=Path(args.mesh).stem)
        summary["files"] = [str(p) for p in paths]
    if args.png:
        on_root(comm, lambda: _render_spectrum(surface, spec, Path(args.png).expanduser()))
    if args.json:
        on_root(comm, lambda: io.write_json(summary, args.json))
    elif comm.rank == 0:
        lam = ", ".join(f"{x:.8g}" for x in spec.eigenvalues)
        print(
            f"{surface.name}: {spec.n_vertices} vertices, {spec.components} component(s), "
            f"P{spec.degree}, {spec.seconds:.3f} s\neigenvalues: {lam}"
        )
    return 0


def _render_spectrum(surface, spec, path, n: int = 6) -> None:

    n = min(n, spec.eigenvalues.size)
    render_fields(
        surface.vertices,
        surface.corner_triangles,
        [spec.eigenvectors[:, i] for i in range(n)],
        path,
        titles=[f"f{i + 1}  λ = {spec.eigenvalues[i]:.4g}" for i in range(n)],
    )


def cmd_run(args) -> int:
    """``fem-lb run``: simulate a scene (VTX, PNG strip, CSV into the output directory)."""

    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    scene = load_scene(args.scene)
    if MPI.COMM_WORLD.rank == 0 and args.verbose:
        print(scene.describe(), file=sys.stderr)
    with StopRequest() as stop:  # a signal during the set-up stops the run before step 1
        summary = Simulation(scene, MPI.COMM_WORLD).run(
            args.steps,
            args.out,
            resume=args.resume,
            checkpoint_every=args.checkpoint_every,
            stop=stop,
            after_first_step=lambda: check_options_used(args.petsc),
        )
    if summary.interrupted:  # the summary line said so
        return EXIT_STATUS[getattr(signal, summary.signal)]
    return 0


def cmd_demo(args) -> int:
    """``fem-lb demo``: the paper's Fig. 6 bar (twisted example) and the bar's eigenfunctions."""

    comm = MPI.COMM_WORLD
    out = Path(args.out)
    if args.steps is not None and args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    run = Simulation(demo_scene(args.steps, out), comm, cache_dir=False).run(out_dir=out)
    if run.interrupted:
        return EXIT_STATUS[getattr(signal, run.signal)]
    t0 = time.perf_counter()
    surface = from_meshio(
        cuboid_bar(length=4.0, width=1.0, height=1.0, h=0.2), name="built-in cuboid bar 4x1x1"
    )
    lb = LaplaceBeltrami(surface, comm, degree=1)
    spec = lb.solve(args.k)
    spec.seconds = time.perf_counter() - t0
    io.write_eigenfunctions(lb, spec, out, stem="bar")
    png = out / "bar_eigenfunctions.png"

    def write() -> None:
        _render_spectrum(surface, spec, png, n=args.k)
        io.write_json({"mesh": surface.name, **spec.to_json()}, str(out / "bar.json"))

    on_root(comm, write)
    if comm.rank == 0:
        print(
            f"demo: {surface.n_vertices} vertices, eigenvalues "
            f"{np.array2string(spec.eigenvalues, precision=4)} in {spec.seconds:.2f} s"
        )
        print(f"demo: wrote {png}, {out / 'bar.bp'} (ParaView) and {out / 'bar.npz'}")
        print(f"demo: Fig. 6 bar with a twisted example: wrote {', '.join(run.files)}")
    return 0


def cmd_mesh(args) -> int:
    """``fem-lb mesh IN OUT``: the tet mesh of a surface and its report (volume,
    components, genus, minimum dihedral angle, time)."""
    from fem_lb.geometry import cached_tetrahedralize
    from fem_lb.simulation.mesh_sources import read_mesh_arrays

    comm = MPI.COMM_WORLD
    if Path(args.output).suffix.lower() not in (".msh", ".vtu"):
        raise ValueError(f"{args.output}: the tet mesh is written as .msh or .vtu")
    mesh = read_mesh_arrays(args.input)
    tris = [np.asarray(c.data) for c in mesh.cells if c.type == "triangle"]
    if not tris:
        raise ValueError(f"{args.input}: no triangles (fem-lb mesh takes a triangle surface)")
    cache = False if args.no_cache else (args.cache or None)
    result = cached_tetrahedralize(
        np.asarray(mesh.points, dtype=np.float64)[:, :3],
        np.concatenate(tris),
        h=args.h,
        quality=args.quality,
        mesher=args.mesher,
        name=str(args.input),
        cache_dir=cache,
        comm=comm,
    )
    error = None
    if comm.rank == 0:
        try:
            tags = np.ones(len(result.tets), dtype=np.int32)  # one physical volume
            data = {"gmsh:physical": [tags], "gmsh:geometrical": [tags]}
            io_mesh = meshio.Mesh(result.points, [("tetra", result.tets)], cell_data=data)
            fmt = "gmsh22" if args.output.lower().endswith(".msh") else None
            meshio.write(args.output, io_mesh, file_format=fmt)
        except OSError as exc:
            error = f"{args.output}: cannot write ({exc})"
    error = comm.bcast(error, root=0)
    if error:
        raise OSError(error)
    if comm.rank == 0:
        if args.json:
            io.write_json(
                {"input": args.input, "output": args.output, **result.report.to_json()}, args.json
            )
        else:
            print("\n".join(result.report.lines()))
    return 0


def cmd_bench(args) -> int:
    """``fem-lb bench NAME`` (a name of :data:`fem_lb.bench.kernels.KERNELS`): rows as JSON."""

    result = run_kernel(args.which, quick=args.quick, repeat=args.repeat)
    if MPI.COMM_WORLD.rank == 0:
        io.write_json({"machine": machine(), **result}, args.json)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``fem-lb``."""
    argv = sys.argv[1:] if argv is None else argv
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="fem-lb: %(message)s"
    )
    try:
        _check_unknown(extra, parser)
        _insert_petsc_options(extra)
        args.petsc = extra
        handler = {
            "eigs": cmd_eigs,
            "run": cmd_run,
            "demo": cmd_demo,
            "bench": cmd_bench,
            "mesh": cmd_mesh,
        }[args.command]
        return handler(args)
    except KeyboardInterrupt:  # a signal outside the step loop (set-up), or a second Ctrl-C
        if args.debug:
            raise
        print("fem-lb: interrupted", file=sys.stderr)
        return EXIT_STATUS[signal.SIGINT]
    except (ValueError, OSError, RuntimeError, SystemError) as exc:
        if _interrupted(exc) and not args.debug:  # Ctrl-C inside a PETSc callback
            print("fem-lb: interrupted", file=sys.stderr)
            return EXIT_STATUS[signal.SIGINT]
        # petsc4py raises some PETSc errors (e.g. a bad option value) as a SystemError
        # caused by the PETSc.Error; other SystemErrors are bugs and keep their traceback
        if args.debug or (isinstance(exc, SystemError) and not _is_input_error(exc.__cause__)):
            raise
        print(f"fem-lb: error: {_error_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT


def _interrupted(exc: BaseException | None) -> bool:
    """Whether a ``KeyboardInterrupt`` is among the causes of ``exc``."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return False


def _is_input_error(exc: BaseException | None) -> bool:
    return isinstance(exc, (ValueError, OSError, RuntimeError))


def _error_line(exc: BaseException) -> str:
    """One line for standard error; PETSc's multi-line errors shortened to their message."""
    if isinstance(exc, SystemError):
        exc = exc.__cause__
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    if len(lines) > 1 and lines[0].startswith("error code"):  # petsc4py.PETSc.Error
        return f"PETSc {lines[0]}: {lines[-1].split('] ', 1)[-1]}"
    return " ".join(lines)


if __name__ == "__main__":
    sys.exit(main())
