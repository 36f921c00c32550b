"""fem-lb: example-based elastic materials in Laplace-Beltrami shape space.

The sub-packages follow the paper's pipeline (Zhu, Li, Wang); imports only go down:

==================  ===============================================================
precompute
``geometry``        surfaces and tet meshes as arrays, masses, the DOLFINx bridge
``spectra``         LB and volume Laplacian eigenpairs (SLEPc), verified by inertia
``registration``    example eigenfunctions registered to the object's (Sec. 5.1)
``shape_space``     projection, bases, examples, regions (Secs. 5.2-7)
run time
``interpolation``   example weights (QP), rigid alignment, discrete shells, target
``control``         coupling and transfer: from the target to the body's control
``body``            the tetrahedral soft body and its backward-Euler SNES step
application
``scene``           scene files: model and parser
``simulation``      a scene simulated: build, correspondences, core, output, demo
``bench``           benchmark kernels (the scripts under ``bench/`` plot them)
``cli``, ``io``     the ``fem-lb`` command, file writers
==================  ===============================================================

``fem_lb.forms`` holds the UFL energy densities and ``fem_lb.meshes`` the gmsh generators.

Importing ``fem_lb`` first (before numpy, dolfinx or petsc4py):

* imports ``dolfinx_solver`` (the PyPI DOLFINx wheel needs it before dolfinx, petsc4py and
  slepc4py; its absence is tolerated so a conda or Docker DOLFINx works too);
* initialises petsc4py, unless the script did already, with the PETSc options of
  ``sys.argv`` (:func:`petsc_argv`): a script's own ``-my_snes_monitor`` reaches PETSc as
  it would with ``petsc4py.init(sys.argv)``, while the script's and pytest's short flags
  (``-h``, ``-k``, ``--out``) stay out of the options database;
* defaults BLAS/OpenMP to one thread per process (an MPI code). Set the variables to
  override.
"""

import os as _os
import re as _re
import sys as _sys

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

try:  # The PyPI wheel must be imported before dolfinx, petsc4py and slepc4py.
    import dolfinx_solver  # noqa: F401
except ImportError:  # conda / Docker DOLFINx works without it
    pass

__all__ = ["OPTIONS_PREFIX", "PETSC_ARGV_GLOBAL", "__version__", "petsc_argv"]

#: the options prefix of every PETSc object fem-lb creates (``fem_lb_snes_``, ``fem_lb_eps_``...)
OPTIONS_PREFIX = "fem_lb_"

#: PETSc options without an underscore in their name (the others all have one)
PETSC_ARGV_GLOBAL = (
    "-info",
    "-help",
    "-version",
    "-malloc",
    "-log_view",
)

#: a PETSc option name: one dash, a letter, and an underscore somewhere (``-ksp_type``,
#: ``-my_snes_monitor``, ``-fem_lb_eps_view``); short flags and ``--long`` options are not
_PETSC_OPTION = _re.compile(r"^-[A-Za-z][A-Za-z0-9]*_[A-Za-z0-9_]*(=.*)?$")


def _is_petsc_option(arg: str) -> bool:
    return bool(_PETSC_OPTION.match(arg)) or arg.split("=")[0] in PETSC_ARGV_GLOBAL


def petsc_argv(argv: list[str]) -> list[str]:
    """The PETSc options in ``argv`` (with their values), program name first.

    An option is ``-name`` with an underscore in the name (every prefixed PETSc option, and
    a script's own), or one of :data:`PETSC_ARGV_GLOBAL`; a following argument that does not
    start with ``-`` (or is a negative number) is its value.

    Args:
        argv: A command line, ``sys.argv`` style.
    """
    out = [argv[0] if argv and not argv[0].startswith("-") else "python"]
    take = False
    for arg in argv[1:]:
        if _is_petsc_option(arg):
            out.append(arg)
            take = "=" not in arg
        elif take and (not arg.startswith("-") or _is_number(arg)):
            out.append(arg)
            take = False
        else:
            take = False
    return out


def _is_number(arg: str) -> bool:
    try:
        float(arg)
    except ValueError:
        return False
    return True


if "petsc4py.PETSc" not in _sys.modules:
    import petsc4py as _petsc4py

    _petsc4py.init(petsc_argv(_sys.argv))

__version__ = "0.1.0"
