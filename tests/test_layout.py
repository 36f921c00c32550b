"""The package layout: imports only go down the pipeline, the numpy layer stays free of
DOLFINx and PETSc, which are imported at module top, and ``import fem_lb`` keeps a script's
own PETSc options.

The structural checks read the sources (``ast``), so they hold for every import, also one
inside a function that no test happens to run.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import fem_lb

ROOT = Path(fem_lb.__file__).parent
#: stage of every top-level module of fem_lb (lower stages may not import higher ones)
STAGES = {
    "parallel": 0,
    "io": 3.5,  # writes spectra (eigenfunctions) and is used by the simulation
    "render": 0,
    "forms": 0,
    "geometry": 1,
    "meshes": 2,
    "spectra": 3,
    "registration": 4,
    "shape_space": 5,
    "interpolation": 6,
    "control": 7,
    "body": 8,
    "scene": 9,
    "simulation": 10,
    "bench": 11,
    "cli": 12,
}
#: packages that are numpy code: no DOLFINx, PETSc, SLEPc, UFL or basix import at all
NUMPY_LAYER = ("geometry", "registration", "shape_space", "interpolation", "control", "scene")
#: modules of the numpy packages that are the DOLFINx bridge
BRIDGES = {"geometry/dolfinx_mesh.py"}
FEM_MODULES = ("dolfinx", "petsc4py", "slepc4py", "ufl", "basix")


def sources() -> list[tuple[str, str, Path]]:
    """``(stage name, path in the package, path)`` of every module of fem_lb, forms and
    meshes included."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        name = rel.parts[0].removesuffix(".py")
        if name != "__init__":
            out.append((name, rel.as_posix(), path))
    if not (ROOT / "forms").is_dir():  # editable install: forms/ and meshes/ at the top
        for pkg in ("forms", "meshes"):
            top = ROOT.parent / pkg
            out += [(pkg, f"{pkg}/{p.name}", p) for p in sorted(top.glob("*.py"))]
    return out


def imports(path: Path) -> list[tuple[str, bool]]:
    """``(module, at module top)`` of every import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text())
    top = {id(node) for node in tree.body}
    for node in tree.body:  # if TYPE_CHECKING: / try: ... except ImportError: at module top
        if isinstance(node, ast.If | ast.Try):
            top |= {id(n) for n in node.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: inside the same package
                continue
            if node.module == "fem_lb":  # from fem_lb import io
                out += [(f"fem_lb.{a.name}", id(node) in top) for a in node.names]
            else:
                out.append((node.module or "", id(node) in top))
    return out


def test_every_module_has_a_stage():
    names = {name for name, _, _ in sources()}
    assert names <= set(STAGES), names - set(STAGES)
    assert {"geometry", "spectra", "body", "simulation", "forms", "meshes"} <= names


def test_imports_only_go_down():
    wrong = []
    for name, rel, path in sources():
        for module, _ in imports(path):
            parts = module.split(".")
            if parts[0] != "fem_lb" or len(parts) < 2:
                continue
            if STAGES[parts[1]] > STAGES[name]:
                wrong.append(f"{rel} imports {module}")
    assert not wrong, "\n".join(wrong)


def test_numpy_layer_does_not_import_dolfinx_or_petsc():
    wrong = []
    for name, rel, path in sources():
        if name not in NUMPY_LAYER or rel in BRIDGES:
            continue
        wrong += [f"{rel} imports {m}" for m, _ in imports(path) if m.split(".")[0] in FEM_MODULES]
    assert not wrong, "\n".join(wrong)


def test_dolfinx_and_petsc_are_imported_at_module_top():
    wrong = []
    for _, rel, path in sources():
        for module, at_top in imports(path):
            if module.split(".")[0] in FEM_MODULES + ("mpi4py",) and not at_top:
                wrong.append(f"{rel}: {module} inside a function")
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize(
    "argv, expected",
    [
        (
            ["x.py", "-my_snes_monitor", "-ksp_type", "cg"],
            ["x.py", "-my_snes_monitor", "-ksp_type", "cg"],
        ),
        (["x.py", "-h", "-k", "name", "--out", "d", "-q"], ["x.py"]),
        (["-c", "-fem_lb_eps_nev", "30", "pos"], ["python", "-fem_lb_eps_nev", "30"]),
        (["x.py", "-my_shift", "-1.5", "-log_view"], ["x.py", "-my_shift", "-1.5", "-log_view"]),
        (["x.py", "-info", "-p", "no:cacheprovider"], ["x.py", "-info"]),
    ],
)
def test_petsc_argv_takes_petsc_options_only(argv, expected):
    assert fem_lb.petsc_argv(argv) == expected


def _run(code: str, *args: str) -> str:
    # a singleton MPI process even under a launcher (the parent's PMI variables removed)
    env = {
        key: val
        for key, val in os.environ.items()
        if not key.startswith(("PMI_", "PMIX_", "HYDRA_", "MPIR_", "OMPI_"))
    }
    res = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=120
    )
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_import_keeps_a_scripts_own_petsc_options():
    code = (
        "import fem_lb\n"
        "from petsc4py import PETSc\n"
        "o = PETSc.Options()\n"
        "print(o.getString('my_snes_monitor', 'lost'), o.getInt('my_ksp_max_it', -1),"
        " o.hasName('k'), o.hasName('h'))"
    )
    out = _run(code, "-my_snes_monitor", "ascii", "-my_ksp_max_it", "7", "-k", "x", "-h")
    assert out == "ascii 7 False False"


def test_import_after_the_scripts_own_petsc_init_changes_nothing():
    code = (
        "import sys\nimport dolfinx_solver\nimport petsc4py\n"
        "petsc4py.init(['script', *sys.argv[1:]])\n"
        "import fem_lb\n"
        "from petsc4py import PETSc\n"
        "print(PETSc.Options().getString('k', 'lost'))"
    )
    assert _run(code, "-k", "kept") == "kept"
