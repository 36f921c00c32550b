"""fem-lb: example-based elastic materials in Laplace-Beltrami shape space.

The pipeline reads like the paper (Zhu, Li, Wang): :mod:`fem_lb.mesh` (load and
validate surfaces) -> :mod:`fem_lb.spectra` (LB eigenpairs with SLEPc) ->
registration -> shape space -> weights/target -> control energy -> stepping.
"""

try:  # The PyPI wheel must be imported before dolfinx, petsc4py and slepc4py.
    import dolfinx_solver  # noqa: F401
except ImportError:  # conda / Docker DOLFINx >= 0.10 works without it
    pass

__version__ = "0.1.0"
