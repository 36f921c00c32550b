"""The PETSc options a scene's ``[solver]`` table may set: a locked-down allow-list.

A scene file names data, never code, files or viewers: every key here takes a number, a
boolean or one of a few enumerated types. Monitors, viewers, option files and Python
solver types are not in the list; whoever wants them passes them on the command line
(``-fem_lb_snes_snes_monitor``), where they are the user's own choice.

Usage: :func:`check_solver_option` raises ``ValueError`` with a one-line reason (a "did you
mean" for a misspelt key); :func:`solver_option_schema` gives the JSON Schema of a value.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

__all__ = [
    "SOLVER_OPTIONS",
    "SOLVER_OPTION_PATTERNS",
    "check_solver_option",
    "solver_option_kind",
    "solver_option_schema",
]

REAL, INT, BOOL = "real", "int", "bool"

_KSP_TYPES = (
    "preonly", "cg", "minres", "gmres", "fgmres", "lgmres", "bcgs", "bicg", "cr", "gcr",
    "tfqmr", "richardson", "chebyshev", "pipecg",
)  # fmt: skip
_PC_TYPES = (
    "lu", "cholesky", "ilu", "icc", "gamg", "jacobi", "bjacobi", "sor", "asm", "none",
)  # fmt: skip

#: option name (without ``-`` and prefix) -> ``"real"``, ``"int"``, ``"bool"`` or the
#: tuple of its allowed strings
SOLVER_OPTIONS: dict[str, str | tuple[str, ...]] = {
    # nonlinear solver
    "snes_type": ("newtonls", "newtontr", "qn", "ngmres", "anderson", "nrichardson", "ncg",
                  "ksponly"),
    "snes_rtol": REAL, "snes_atol": REAL, "snes_stol": REAL, "snes_divergence_tolerance": REAL,
    "snes_max_it": INT, "snes_max_funcs": INT, "snes_max_fail": INT,
    "snes_max_linear_solve_fail": INT,
    "snes_lag_jacobian": INT, "snes_lag_preconditioner": INT,
    "snes_lag_jacobian_persists": BOOL, "snes_lag_preconditioner_persists": BOOL,
    "snes_force_iteration": BOOL, "snes_error_if_not_converged": BOOL,
    "snes_ksp_ew": BOOL, "snes_ksp_ew_version": INT,
    "snes_linesearch_type": ("bt", "basic", "l2", "cp", "nleqerr"),
    "snes_linesearch_order": INT, "snes_linesearch_damping": REAL,
    "snes_linesearch_maxstep": REAL, "snes_linesearch_max_it": INT,
    "snes_linesearch_minlambda": REAL, "snes_linesearch_alpha": REAL,
    "snes_trtol": REAL,
    "snes_qn_m": INT, "snes_qn_type": ("lbfgs", "broyden", "badbroyden"),
    "snes_qn_scale_type": ("none", "scalar", "diagonal", "jacobian"),
    "snes_qn_restart_type": ("none", "powell", "periodic"),
    # linear solver and preconditioner
    "ksp_type": _KSP_TYPES,
    "ksp_rtol": REAL, "ksp_atol": REAL, "ksp_divtol": REAL, "ksp_max_it": INT,
    "ksp_gmres_restart": INT,
    "ksp_norm_type": ("none", "preconditioned", "unpreconditioned", "natural"),
    "ksp_initial_guess_nonzero": BOOL, "ksp_error_if_not_converged": BOOL,
    "pc_type": _PC_TYPES,
    "pc_factor_mat_solver_type": ("mumps", "petsc", "superlu_dist"),
    "pc_factor_mat_ordering_type": ("nd", "rcm", "qmd", "amd", "natural", "1wd", "metisnd"),
    "pc_factor_shift_type": ("none", "nonzero", "positive_definite", "inblocks"),
    "pc_factor_shift_amount": REAL,
    "pc_gamg_type": ("agg", "classical", "geo"), "pc_gamg_threshold": REAL,
    "pc_gamg_agg_nsmooths": INT, "pc_gamg_square_graph": INT,
    "pc_gamg_aggressive_coarsening": INT, "pc_gamg_coarse_eq_limit": INT,
    "pc_gamg_reuse_interpolation": BOOL,
    "pc_mg_levels": INT, "pc_mg_cycle_type": ("v", "w"),
    "mg_levels_ksp_type": _KSP_TYPES, "mg_levels_pc_type": _PC_TYPES,
    "mg_levels_ksp_max_it": INT,
    "pc_jacobi_type": ("diagonal", "rowmax", "rowsum"),
    "pc_sor_omega": REAL, "pc_sor_its": INT, "pc_asm_overlap": INT,
    "sub_ksp_type": _KSP_TYPES, "sub_pc_type": _PC_TYPES,
}  # fmt: skip

#: families of numbered options: regular expression -> kind (MUMPS control parameters)
SOLVER_OPTION_PATTERNS: dict[str, str] = {
    r"^mat_mumps_icntl_[0-9]+$": INT,
    r"^mat_mumps_cntl_[0-9]+$": REAL,
}

#: words that mark what a scene may never ask for, with the reason shown
_FORBIDDEN = (
    ("python", "no Python solver types"),
    ("monitor", "no monitors"),
    ("view", "no viewers"),
    ("options_file", "no option files"),
    ("draw", "no viewers"),
)


def solver_option_kind(key: str) -> str | tuple[str, ...] | None:
    """The kind of allowed option ``key`` (``None``: not allowed)."""
    if key in SOLVER_OPTIONS:
        return SOLVER_OPTIONS[key]
    for pattern, kind in SOLVER_OPTION_PATTERNS.items():
        if re.match(pattern, key):
            return kind
    return None


def check_solver_option(key: str, value: Any) -> None:
    """Raise ``ValueError`` (one line) unless ``key = value`` is an allowed option.

    Args:
        key: The option name, without ``-`` and prefix.
        value: The TOML value.
    """
    kind = solver_option_kind(key)
    if kind is None:
        for word, reason in _FORBIDDEN:
            if word in key:
                raise ValueError(
                    f"{key!r} is not allowed in a scene ({reason}); pass it on the command "
                    f"line instead, e.g. -fem_lb_snes_{key}"
                )
        close = difflib.get_close_matches(key, list(SOLVER_OPTIONS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ValueError(
            f"{key!r} is not a PETSc option a scene may set{hint} (the list is in "
            "fem_lb.scene.SOLVER_OPTIONS; others go on the command line)"
        )
    if isinstance(kind, tuple):
        if not isinstance(value, str) or value not in kind:
            raise ValueError(f"{key} = {value!r} is not one of {', '.join(map(repr, kind))}")
    elif kind == BOOL:
        if not isinstance(value, bool):
            raise ValueError(f"{key}: expected a boolean, got {value!r}")
    elif kind == INT:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{key}: expected an integer, got {value!r}")
    elif isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{key}: expected a finite number, got {value!r}")


def solver_option_schema(kind: str | tuple[str, ...]) -> dict[str, Any]:
    """JSON Schema of an option of ``kind``."""
    if isinstance(kind, tuple):
        return {"enum": list(kind)}
    return {"type": {REAL: "number", INT: "integer", BOOL: "boolean"}[kind]}
