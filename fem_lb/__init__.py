"""fem-lb: example-based elastic materials in Laplace-Beltrami shape space.

The pipeline reads like the paper (Zhu, Li, Wang): :mod:`fem_lb.mesh` (load and
validate surfaces) -> :mod:`fem_lb.spectra` (LB eigenpairs with SLEPc) ->
registration -> shape space -> weights/target -> control energy -> stepping.

Importing ``fem_lb`` first (before numpy, dolfinx or petsc4py):

* imports ``dolfinx_solver`` (the PyPI DOLFINx wheel needs it before dolfinx, petsc4py and
  slepc4py; its absence is tolerated so a conda or Docker DOLFINx >= 0.10 works too);
* initialises petsc4py with the PETSc options of ``sys.argv`` (those starting with
  ``-fem_lb_`` and a few diagnostics such as ``-log_view``) so that options on a script's
  command line (e.g. ``-fem_lb_eps_eps_view``) are seen;
* defaults BLAS/OpenMP to one thread per process (an MPI code; oversubscribed BLAS
  threads made small dense products 10x slower here). Set the variables to override.
"""

import os as _os
import sys as _sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

try:  # The PyPI wheel must be imported before dolfinx, petsc4py and slepc4py.
    import dolfinx_solver  # noqa: F401
except ImportError:  # conda / Docker DOLFINx >= 0.10 works without it
    pass

#: PETSc options taken from a script's command line: fem-lb's own prefixes and a few
#: global diagnostics (other arguments belong to the script, or to pytest)
PETSC_ARGV_PREFIXES = ("-fem_lb_",)
PETSC_ARGV_GLOBAL = (
    "-log_view",
    "-info",
    "-help",
    "-options_left",
    "-options_view",
    "-on_error_abort",
    "-malloc_debug",
    "-start_in_debugger",
)


def petsc_argv(argv: list[str]) -> list[str]:
    """The PETSc options in ``argv`` (with their values), program name first."""
    out = [argv[0] if argv and not argv[0].startswith("-") else "python"]
    take = False
    for arg in argv[1:]:
        if arg.startswith(PETSC_ARGV_PREFIXES) or arg.split("=")[0] in PETSC_ARGV_GLOBAL:
            out.append(arg)
            take = True
        elif take and not arg.startswith("-"):
            out.append(arg)
            take = False
        else:
            take = False
    return out


if "petsc4py.PETSc" not in _sys.modules:
    import petsc4py as _petsc4py

    _petsc4py.init(petsc_argv(_sys.argv))

__version__ = "0.1.0"
