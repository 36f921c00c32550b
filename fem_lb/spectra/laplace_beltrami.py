"""Laplace-Beltrami eigenpairs of a surface with SLEPc, verified by inertia.

``eigenpairs(surface, k)`` (or :class:`LaplaceBeltrami` to keep the operators): the ``k``
smallest nonzero eigenpairs, zero modes excluded, no cluster member skipped, values at the
input vertices on every rank. Collective. Options: prefixes ``fem_lb_eps_`` (eigensolver)
and ``fem_lb_inertia_`` (inertia count). Design: ``docs/design/spectra.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import dolfinx.fem
import dolfinx.fem.petsc
import dolfinx.mesh
import numpy as np
import ufl
from mpi4py import MPI
from petsc4py import PETSc
from slepc4py import SLEPc

from fem_lb.forms import laplace_beltrami as lb_forms
from fem_lb.geometry import MeshError, SurfaceMesh, TetMesh, connected_components
from fem_lb.geometry.dolfinx_mesh import VertexOrder, to_dolfinx
from fem_lb.parallel import allreduce, default_comm, info, petsc_options
from fem_lb.spectra.p1 import RangeOrder, p1_matrices
from fem_lb.spectra.spectrum import CLUSTER_RTOL, Spectrum, SpectrumError, clusters_of

__all__ = [
    "ASSEMBLY",
    "EPS_PREFIX",
    "FRESH_COUNT_DOFS",
    "INERTIA_PREFIX",
    "LaplaceBeltrami",
    "RETRY_KEYS",
    "Eigensolve",
    "default_ncv",
    "eigenpairs",
]


EPS_PREFIX = "fem_lb_eps_"
INERTIA_PREFIX = "fem_lb_inertia_"
#: how :class:`LaplaceBeltrami` assembles: ``"auto"`` (``"arrays"`` for P1 on flat
#: triangles, else ``"dolfinx"``), ``"arrays"`` (:func:`~fem_lb.spectra.p1.p1_matrices`, no
#: DOLFINx mesh) or ``"dolfinx"`` (the UFL forms of :mod:`fem_lb.forms.laplace_beltrami`)
ASSEMBLY = ("auto", "arrays", "dolfinx")
#: caller options that a retry overrides (the subspace is what it enlarges)
RETRY_KEYS = ("eps_nev", "eps_ncv", "eps_mpd")
#: from this many degrees of freedom the inertia count is a fresh MUMPS LDL^T instead of the
#: numeric refactorisation of PETSc's own Cholesky (one process; MUMPS's analysis plus its
#: BLAS-3 numeric factorisation grow slower; a kept MUMPS factor is still reused;
#: docs/design/spectra.md)
FRESH_COUNT_DOFS = 100_000
#: METIS nested dissection for PETSc's Cholesky when PETSc has METIS (else its own ``nd``)
_HAS_METIS = bool(PETSc.Sys.hasExternalPackage("metis"))

#: one eigen-solve: :meth:`LaplaceBeltrami.krylov_schur`'s signature and result
Eigensolve = Callable[..., tuple[np.ndarray, list[np.ndarray], np.ndarray, int]]


def default_ncv(nev: int) -> int:
    """The Krylov–Schur subspace for ``nev`` eigenpairs when the caller sets none.

    ``max(2 nev - 4, nev + 15)``: about ARPACK's ``2 k + 1`` (what LaPy gets); fewer basis
    vectors to orthogonalise against than ``2 nev + 10`` for the same number of solves.

    Args:
        nev: Number of eigenpairs asked of SLEPc.
    """
    return max(2 * nev - 4, nev + 15)


class _MaxIterations(SpectrumError):
    """SLEPc stopped at its iteration limit (retried with a larger subspace)."""


class LaplaceBeltrami:
    r"""Assembled LB operators of a surface, ready for eigen-solves. Collective.

    Args:
        surface: The mesh (identical on all ranks).
        comm: MPI communicator.
        degree: Lagrange degree (1, 2 or 3).
        lumped: Use the lumped (nodal-quadrature) mass; refused for degree 2.
        assembly: One of :data:`ASSEMBLY`; ``"arrays"`` needs degree 1 on flat triangles.

    Attributes:
        surface: The mesh (a :class:`~fem_lb.geometry.TetMesh` for :class:`VolumeLaplacian`).
        degree: Lagrange degree.
        lumped: Whether the mass is lumped.
        assembly: ``"arrays"`` or ``"dolfinx"`` (what ``"auto"`` chose).
        K: Stiffness matrix.
        M: Mass matrix (lumped or consistent).
        components: Number of connected components (zero modes).
        vertex_order: Owned rows of ``K`` and ``M`` in input vertex order
            (:class:`~fem_lb.geometry.dolfinx_mesh.VertexOrder` or
            :class:`~fem_lb.spectra.p1.RangeOrder`).
        vectors: Owned-row arrays of the last :meth:`solve`'s eigenvectors (empty before).
        B: For degree 2, 3: the mixed mass :math:`B_{vj} = \int \phi^{P1}_v \psi_j` (P1
            test, degree-``degree`` trial), ``None`` for degree 1.
        vertex_order_p1: The P1 space's vertex order (degree 2, 3; else ``None``).
    """

    def __init__(
        self,
        surface: SurfaceMesh,
        comm: MPI.Intracomm,
        *,
        degree: int = 1,
        lumped: bool = False,
        assembly: str = "auto",
    ):
        if degree not in (1, 2, 3):
            raise ValueError(f"degree must be 1, 2 or 3, got {degree}")
        if lumped and degree == 2:
            raise ValueError(
                "lumped mass is singular for degree 2 (the nodal weights at the vertices "
                "vanish); use the consistent mass or degree 1 or 3"
            )
        if assembly not in ASSEMBLY:
            raise ValueError(f"assembly must be one of {ASSEMBLY}, got {assembly!r}")
        flat_p1 = degree == 1 and surface.order == 1
        if assembly == "arrays" and not flat_p1:
            raise ValueError(
                f"assembly='arrays' is P1 on flat triangles; got degree {degree} on "
                f"geometry order {surface.order}"
            )
        components = connected_components(surface.n_vertices, surface.triangles)[0]
        if assembly == "dolfinx" or not flat_p1:
            self._setup(surface, to_dolfinx(surface, comm), degree, lumped, components, 3)
            return
        self._init_common(surface, None, degree, lumped, components)
        self.assembly = "arrays"
        self.K, self.M, (lo, hi) = p1_matrices(
            surface.vertices, surface.corner_triangles, comm, lumped=lumped
        )
        self._flag_symmetric()
        self.vertex_order = RangeOrder(comm, lo, hi, surface.n_vertices)
        self._comm = comm

    def _init_common(
        self,
        surface: SurfaceMesh | TetMesh,
        mesh: dolfinx.mesh.Mesh | None,
        degree: int,
        lumped: bool,
        components: int,
    ) -> None:
        """Set the attributes both assemblies share."""
        self.surface = surface
        self.degree = degree
        self.lumped = lumped
        self.assembly = "dolfinx"
        self.components = int(components)
        self.vectors: list[np.ndarray] = []
        self._mesh = mesh
        self._V: dolfinx.fem.FunctionSpace | None = None
        self._comm: MPI.Intracomm = mesh.comm if mesh is not None else MPI.COMM_SELF
        #: the shift-and-invert factorisation of the last solve (reused by the inertia count)
        self._factor: tuple[PETSc.KSP, PETSc.Mat, float] | None = None
        self.B: PETSc.Mat | None = None
        self.vertex_order_p1: VertexOrder | None = None

    def _setup(
        self,
        surface: SurfaceMesh | TetMesh,
        mesh: dolfinx.mesh.Mesh,
        degree: int,
        lumped: bool,
        components: int,
        corners: int,
    ) -> None:
        """Set every attribute: the Lagrange space of ``degree`` on ``mesh`` and the stiffness
        ``K`` and mass ``M`` (lumped or consistent) of :mod:`fem_lb.forms.laplace_beltrami` on
        it (any cell type: the forms are written for manifold and volume meshes alike), the
        vertex order of the cells' ``corners`` vertices. Collective."""
        self._init_common(surface, mesh, degree, lumped, components)
        self._V = dolfinx.fem.functionspace(mesh, ("Lagrange", degree))
        u, v = ufl.TrialFunction(self._V), ufl.TestFunction(self._V)
        mform = lb_forms.lumped_mass(u, v) if lumped else lb_forms.mass(u, v)
        self.K: PETSc.Mat = dolfinx.fem.petsc.assemble_matrix(
            dolfinx.fem.form(lb_forms.stiffness(u, v))
        )
        self.K.assemble()
        self.M: PETSc.Mat = dolfinx.fem.petsc.assemble_matrix(dolfinx.fem.form(mform))
        self.M.assemble()
        self._flag_symmetric()
        self.vertex_order: VertexOrder | RangeOrder = VertexOrder(
            self._V, corners, surface.n_vertices
        )
        if degree > 1:  # the consistent P1 projection of P2/P3 functions (their loads)
            V1 = dolfinx.fem.functionspace(mesh, ("Lagrange", 1))
            self.B = dolfinx.fem.petsc.assemble_matrix(
                dolfinx.fem.form(lb_forms.mass(u, ufl.TestFunction(V1)))
            )
            self.B.assemble()
            self.vertex_order_p1 = VertexOrder(V1, corners, surface.n_vertices)

    def _flag_symmetric(self) -> None:
        self.K.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.M.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.M.setOption(PETSc.Mat.Option.SPD, True)

    @property
    def mesh(self) -> dolfinx.mesh.Mesh:
        """The distributed DOLFINx mesh (made on first use for ``assembly="arrays"``)."""
        if self._mesh is None:
            self._mesh = to_dolfinx(self.surface, self._comm)
        return self._mesh

    @property
    def V(self) -> dolfinx.fem.FunctionSpace:
        """The Lagrange space (made on first use for ``assembly="arrays"``; its dof layout
        is then not that of ``K``: use :meth:`eigenfunctions`)."""
        if self._V is None:
            self._V = dolfinx.fem.functionspace(self.mesh, ("Lagrange", self.degree))
        return self._V

    def eigenfunctions(self, prefix: str = "phi_") -> list[dolfinx.fem.Function]:
        """The last :meth:`solve`'s eigenvectors as functions of :attr:`V`. Collective.

        Args:
            prefix: Function names are ``prefix`` + 1-based index.
        """
        funcs = []
        if self.assembly == "arrays":
            values = self.vertex_values(self.vectors)
            nodes = VertexOrder(self.V, 3, self.surface.n_vertices).node_vertex
        for i, vec in enumerate(self.vectors):
            f = dolfinx.fem.Function(self.V, name=f"{prefix}{i + 1}")
            if self.assembly == "arrays":
                f.x.array[:] = values[nodes, i]
            else:
                f.x.array[: vec.size] = vec
                f.x.scatter_forward()
            funcs.append(f)
        return funcs

    def loads(self, arrays: list[np.ndarray]) -> np.ndarray | None:
        r""":math:`\int f\,\phi^{P1}_v` of degree-2/3 functions at every vertex, on every
        rank (``None`` for degree 1, where it is :math:`Mf`). Collective.

        Args:
            arrays: Local owned dof arrays (one per function).
        """
        if self.B is None or self.vertex_order_p1 is None:
            return None
        x, y = self.B.createVecRight(), self.B.createVecLeft()
        out = []
        for arr in arrays:
            x.array[:] = arr
            self.B.mult(x, y)
            out.append(y.array.copy())
        x.destroy()
        y.destroy()
        if not out:
            return np.zeros((self.vertex_order_p1.n_vertices, 0))
        return self.vertex_order_p1.gather(np.column_stack(out))

    @property
    def comm(self) -> MPI.Intracomm:
        """The mesh communicator."""
        return self._comm

    @property
    def n_dofs(self) -> int:
        """Global number of degrees of freedom."""
        return int(self.K.getSize()[0])

    def vertex_values(self, arrays: list[np.ndarray]) -> np.ndarray:
        """Gather owned dof values to ``(n_vertices, len(arrays))`` on every rank. Collective.

        Args:
            arrays: Local owned dof arrays (one per function).
        """
        if not arrays:
            return np.zeros((self.vertex_order.n_vertices, 0))
        return self.vertex_order.gather(np.column_stack(arrays))

    def count_below(self, theta: float) -> int:
        """Number of eigenvalues below ``theta`` by Sylvester's inertia. Collective.

        Factorises :math:`K - \\theta M = LDL^T`. Right after a :meth:`solve` attempt, the
        numeric factorisation reuses the ordering and symbolic factorisation of that
        attempt's shift-and-invert; otherwise (or if that factorisation meets a zero pivot,
        or from :data:`FRESH_COUNT_DOFS` on where the kept factor is PETSc's own) a fresh
        MUMPS :math:`LDL^T` with pivoting (prefix ``fem_lb_inertia_``).
        """
        if (
            self._factor is not None
            and self.n_dofs >= FRESH_COUNT_DOFS
            and self._factor[0].getPC().getFactorSolverType() == "petsc"
        ):
            self._release_factor()  # large: a fresh MUMPS count beats PETSc's refactorisation
        count = self._reused_inertia(theta)
        if count is not None:
            return count
        return _inertia_count(self.K, self.M, theta)

    def _reused_inertia(self, theta: float) -> int | None:
        """The count from the kept shift-and-invert factorisation, refactorised numerically
        at ``theta`` (same pattern); None if there is none or it failed. Collective."""
        if self._factor is None:
            return None
        ksp, T, shift = self._factor
        T.axpy(shift - theta, self.M, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
        self._factor = (ksp, T, theta)
        pc = ksp.getPC()
        try:
            pc.setUp()
            failed = int(pc.getFailedReason()) != 0
            if not failed:
                nneg, nzero, _ = pc.getFactorMatrix().getInertia()
        except PETSc.Error:
            failed = True
        if allreduce(self.comm, int(failed), op="max"):
            self._release_factor()
            return None
        return int(nneg + nzero)

    def _release_factor(self) -> None:
        if self._factor is not None:
            ksp, T, _ = self._factor
            ksp.destroy()
            T.destroy()
        self._factor = None

    def solve(
        self,
        k: int,
        *,
        tol: float = 1e-10,
        ncv: int | None = None,
        options: Mapping[str, Any] | None = None,
        verify: bool = True,
        complete_clusters: bool = False,
        max_attempts: int = 4,
        eigensolve: Eigensolve | None = None,
    ) -> Spectrum:
        """The ``k`` smallest nonzero eigenpairs. Collective.

        Args:
            k: Number of nonzero eigenpairs.
            tol: SLEPc relative tolerance.
            ncv: Subspace dimension (default :func:`default_ncv`; the inertia check catches
                skips).
            options: Caller options under ``fem_lb_eps_`` (e.g. ``{"eps_tol": 1e-10}``).
            verify: Check with an inertia count that no eigenvalue was skipped.
            complete_clusters: Extend ``k`` so that the last cluster is returned whole.
            max_attempts: Solves with growing subspaces before giving up.
            eigensolve: The solve of one attempt (default :meth:`krylov_schur`); a test or a
                diagnostic wraps it to see or alter what each attempt returns.

        Raises:
            MeshError: ``k`` is not below the number of degrees of freedom.
            SpectrumError: SLEPc diverged or the inertia check never agreed.
        """
        t0 = time.perf_counter()
        eigensolve = self.krylov_schur if eigensolve is None else eigensolve
        ncomp = self.components
        ndofs = self.n_dofs
        name = self.surface.name
        if k < 1:
            raise ValueError(f"k must be positive, got {k}")
        if k + ncomp >= ndofs:
            raise MeshError(
                f"{name}: k = {k} eigenpairs (+{ncomp} zero modes) need more than the "
                f"{ndofs} degrees of freedom of this mesh at degree {self.degree}"
            )
        area = self.surface.area()  # identical on every rank
        sigma = -0.1 * 4.0 * np.pi / area  # below 0 (SPD shift); Weyl scale keeps it scale-free
        want = k + ncomp
        nev = min(want + max(3, want // 10), ndofs - 1)
        ncv_attempt = ncv
        attempts = 0
        iterations = 0
        verified = False
        while True:
            attempts += 1
            ncv_use = min(ncv_attempt or default_ncv(nev), ndofs)
            opts = (
                options
                if attempts == 1
                else {key: val for key, val in (options or {}).items() if key not in RETRY_KEYS}
            )
            try:
                lam, vecs, res, its = eigensolve(
                    nev,
                    ncv_use,
                    sigma,
                    tol,
                    opts,
                    force=attempts > 1,
                    want=want,
                    complete=complete_clusters,
                )
            except _MaxIterations as exc:
                if attempts >= max_attempts:
                    raise SpectrumError(str(exc)) from None
                info(self.comm, "%s; retrying with a larger subspace", exc)
                ncv_attempt = min(max(2 * ncv_use, 4 * nev), ndofs)
                continue
            iterations += its
            groups = clusters_of(lam)
            # the cluster holding the last wanted eigenvalue must end before the last one
            # computed, or we cannot tell whether it continues
            if len(lam) < want:
                gi = None
            else:
                gi = next(i for i, g in enumerate(groups) if want - 1 in g)
            open_end = gi is not None and gi == len(groups) - 1
            if gi is None or (open_end and not verify):
                nev = min(nev + max(4, nev // 2, len(groups[-1]) + 2), ndofs - 1)
                if attempts >= max_attempts or nev >= ndofs - 1:
                    raise SpectrumError(f"{name}: could not complete the last eigenvalue cluster")
                continue
            end = groups[gi][-1] + 1  # eigenvalues through the end of that cluster
            if not verify:
                break
            # an open cluster (touching the last computed value) is closed by the count: no
            # eigenvalue in [lam_last, theta) means the chain of CLUSTER_RTOL gaps ends there
            theta = (
                lam[-1] * (1 + 1e3 * CLUSTER_RTOL) if open_end else 0.5 * (lam[end - 1] + lam[end])
            )
            count = self.count_below(theta)
            if count == end:
                verified = True
                break
            info(
                self.comm,
                "%s: inertia counts %d eigenvalues below %.6g, SLEPc found %d; "
                "retrying with a larger subspace",
                name,
                count,
                theta,
                end,
            )
            if attempts >= max_attempts:
                raise SpectrumError(
                    f"{name}: SLEPc missed {count - end} eigenvalue(s) below {theta:.6g} after "
                    f"{attempts} attempts (raise -{EPS_PREFIX}eps_ncv)"
                )
            nev = min(max(nev, count + 4), ndofs - 1)
            ncv_attempt = min(max(2 * ncv_use, 4 * nev), ndofs)
        self._release_factor()
        zero = lam[:ncomp]
        if ncomp and np.max(np.abs(zero)) > 1e-6 * lam[ncomp]:
            raise SpectrumError(
                f"{name}: expected {ncomp} zero eigenvalue(s) (one per component), "
                f"got {zero.tolist()}"
            )
        stop = end if complete_clusters else want
        lam_out = lam[ncomp:stop]
        vec_out = vecs[ncomp:stop]
        values = self.vertex_values(vec_out)
        signs = _signs(values)
        values = values * signs
        self.vectors = [v * s for v, s in zip(vec_out, signs, strict=True)]
        loads = self.loads(self.vectors)
        seconds = time.perf_counter() - t0
        return Spectrum(
            eigenvalues=lam_out,
            eigenvectors=values,
            components=ncomp,
            n_vertices=self.surface.n_vertices,
            n_dofs=ndofs,
            degree=self.degree,
            geometry_order=self.surface.order,
            lumped=self.lumped,
            seconds=seconds,
            clusters=clusters_of(lam_out),
            iterations=iterations,
            attempts=attempts,
            verified=verified,
            residuals=res[ncomp:stop],
            loads=loads,
        )

    def krylov_schur(
        self,
        nev: int,
        ncv: int,
        sigma: float,
        tol: float,
        options: Mapping[str, Any] | None,
        *,
        force: bool = False,
        want: int | None = None,
        complete: bool = False,
    ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray, int]:
        """One SLEPc solve: what :meth:`solve` calls for each attempt. Collective.

        Args:
            nev: Number of eigenpairs asked for.
            ncv: Subspace dimension.
            sigma: Shift (the target).
            tol: Relative tolerance.
            options: Caller options under ``fem_lb_eps_``.
            force: Enlarge what the options set to at least ``nev`` and ``ncv`` (a retry).
            want: Number of vectors returned (default all converged).
            complete: Return vectors through the end of the ``want``-th one's cluster.

        Returns:
            ``(eigenvalues, vectors, residuals, restarts)``: all converged eigenvalues
            ascending; owned-dof arrays and relative residuals only for the first ``want``
            of them (through the end of that cluster if ``complete``), M-orthonormalised.

        Raises:
            SpectrumError: SLEPc diverged (at its iteration limit: retried by :meth:`solve`).
        """
        eps = _shift_invert_eps(self.K, self.M, nev, ncv, sigma, tol, options, force, self.n_dofs)
        try:
            eps.solve()
            reason = eps.getConvergedReason()
            nconv = eps.getConverged()
            if reason == SLEPc.EPS.ConvergedReason.DIVERGED_ITS:
                raise _MaxIterations(
                    f"{self.surface.name}: SLEPc reached its iteration limit with {nconv} of "
                    f"{nev} eigenpairs converged (ncv = {ncv})"
                )
            if reason < 0:
                raise SpectrumError(
                    f"{self.surface.name}: SLEPc diverged ({reason}) after "
                    f"{eps.getIterationNumber()} iterations, {nconv} converged"
                )
            lam = np.array([eps.getEigenvalue(i).real for i in range(nconv)])
            order = np.argsort(lam, kind="stable")
            lam = lam[order]
            n_out = nconv if want is None else min(want, nconv)
            if complete and 0 < n_out < nconv:
                n_out = next(g for g in clusters_of(lam) if n_out - 1 in g)[-1] + 1
            vecs = []
            res = np.empty(n_out)
            xr = self.K.createVecRight()
            for j, i in enumerate(order[:n_out]):
                eps.getEigenvector(int(i), xr)
                res[j] = eps.computeError(int(i), SLEPc.EPS.ErrorType.RELATIVE)
                vecs.append(xr.array.copy())
            its = eps.getIterationNumber()
            xr.destroy()
            self._keep_factor(eps, sigma)
        finally:
            eps.destroy()
        vecs = self._m_orthonormalise(vecs, lam[:n_out])
        return lam, vecs, res, its

    def _keep_factor(self, eps: SLEPc.EPS, sigma: float) -> None:
        """Keep the factorised :math:`K - \\sigma M` of ``eps``'s shift-and-invert for
        :meth:`count_below` (where its factor reports an inertia: PETSc's own or MUMPS)."""
        self._release_factor()
        ksp = eps.getST().getKSP()
        pc = ksp.getPC()
        if pc.getType() != PETSc.PC.Type.CHOLESKY or pc.getFactorSolverType() not in (
            "petsc",
            "mumps",
        ):
            return
        T = ksp.getOperators()[0]  # the Python references keep both alive after eps
        # destroying eps resets its ST's KSP (operators and factor gone): hand the ST a
        # fresh KSP so that the one holding the factor leaves with us, untouched
        st = eps.getST()
        spare = PETSc.KSP().create(ksp.getComm())
        st.setKSP(spare)
        spare.destroy()
        self._factor = (ksp, T, sigma)

    def gram(self, vecs: list[np.ndarray]) -> np.ndarray:
        """The global M-Gram matrix :math:`X^TMX` of owned-dof arrays. Collective.

        Args:
            vecs: Owned-dof arrays (e.g. :attr:`vectors`).

        Returns:
            ``(len(vecs), len(vecs))``, the same on every rank.
        """
        x = self.M.createVecRight()
        y = self.M.createVecLeft()
        X = np.column_stack(vecs)
        MX = np.empty_like(X)
        for j in range(X.shape[1]):
            x.array[:] = X[:, j]
            self.M.mult(x, y)
            MX[:, j] = y.array
        x.destroy()
        y.destroy()
        return allreduce(self.comm, X.T @ MX)

    def _m_orthonormalise(self, vecs: list[np.ndarray], lam: np.ndarray) -> list[np.ndarray]:
        """Löwdin-orthonormalise in the M inner product, cluster by cluster. Collective."""
        if not vecs:
            return vecs
        X = np.column_stack(vecs)
        G = self.gram(vecs)
        out = X.copy()
        for g in clusters_of(lam, 1e-6):
            w, U = np.linalg.eigh(G[np.ix_(g, g)])
            out[:, g] = X[:, g] @ (U / np.sqrt(w)) @ U.T
        return [out[:, j].copy() for j in range(out.shape[1])]


def _inertia_count(K: PETSc.Mat, M: PETSc.Mat, theta: float) -> int:
    """Eigenvalues of :math:`K\\phi = \\lambda M\\phi` below ``theta`` (inertia). Collective."""
    A = K.duplicate(copy=True)
    A.axpy(-theta, M, structure=PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
    A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
    ksp = PETSc.KSP().create(K.getComm())
    ksp.setOptionsPrefix(INERTIA_PREFIX)
    ksp.setOperators(A)
    defaults = {
        "ksp_type": "preonly",
        "pc_type": "cholesky",
        "pc_factor_mat_solver_type": "mumps",
        "mat_mumps_icntl_13": 1,  # inertia needs no ScaLAPACK root node in parallel
        "mat_mumps_icntl_24": 1,  # null pivot detection: a zero eigenvalue at theta
    }
    try:
        with petsc_options(INERTIA_PREFIX, defaults):
            ksp.setFromOptions()
            ksp.setUp()
        nneg, nzero, _ = ksp.getPC().getFactorMatrix().getInertia()
    finally:
        ksp.destroy()
        A.destroy()
    return int(nneg + nzero)


def _shift_invert_eps(
    K: PETSc.Mat,
    M: PETSc.Mat,
    nev: int,
    ncv: int,
    sigma: float,
    tol: float,
    options: Mapping[str, Any] | None,
    force: bool,
    n_dofs: int,
) -> SLEPc.EPS:
    """A configured Krylov–Schur shift-and-invert solver of :math:`K\\phi = \\lambda M\\phi`
    (prefix ``fem_lb_eps_``) with ``n_dofs`` degrees of freedom. Collective."""
    eps = SLEPc.EPS().create(K.getComm())
    eps.setOptionsPrefix(EPS_PREFIX)
    eps.setOperators(K, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    defaults = {
        "eps_type": "krylovschur",
        "eps_nev": nev,
        "eps_ncv": ncv,
        "eps_tol": tol,
        "eps_max_it": 300,
        "eps_target": sigma,
        "eps_target_magnitude": None,
        "eps_purify": False,  # M is SPD: purification only costs solves
        "st_type": "sinvert",
        "st_ksp_type": "preonly",
        "st_pc_type": "cholesky",
        # PETSc's own Cholesky is the faster one on one process (its triangular solves are
        # 3x MUMPS's, and Krylov-Schur is mostly solves); METIS nested dissection gives it
        # the least fill (docs/design/spectra.md); MUMPS is the parallel one
        "st_pc_factor_mat_solver_type": "petsc" if K.getComm().getSize() == 1 else "mumps",
        "st_pc_factor_mat_ordering_type": "metisnd" if _HAS_METIS else "nd",
        # MUMPS: what the inertia count on the same factorisation needs (count_below)
        "st_mat_mumps_icntl_13": 1,
        "st_mat_mumps_icntl_24": 1,
    }
    try:
        with petsc_options(EPS_PREFIX, defaults, options):
            eps.setFromOptions()
            # a retry must get at least what it asks for, whatever the options said
            nev_set, ncv_set, mpd = eps.getDimensions()
            if force and (nev_set < nev or ncv_set < ncv):
                nev_set = max(nev_set, nev)
                ncv_set = max(ncv_set, ncv)
            # Krylov-Schur needs a subspace larger than nev
            eps.setDimensions(nev_set, min(max(ncv_set, nev_set + 2), n_dofs), mpd)
            # the factorisation reads its solver's options (MUMPS: ICNTL) when it is made
            eps.setUp()
    except BaseException:
        eps.destroy()
        raise
    return eps


def _signs(values: np.ndarray) -> np.ndarray:
    """Deterministic signs: the entry of largest magnitude (first such) becomes positive."""
    if values.size == 0:
        return np.ones(values.shape[1])
    idx = np.argmax(np.abs(values), axis=0)
    s = np.sign(values[idx, np.arange(values.shape[1])])
    s[s == 0] = 1.0
    return s


def eigenpairs(
    surface: SurfaceMesh,
    k: int,
    *,
    comm: MPI.Intracomm | None = None,
    degree: int = 1,
    lumped: bool = False,
    **solve_kwargs: Any,
) -> Spectrum:
    """The ``k`` smallest nonzero LB eigenpairs of ``surface``. Collective.

    Args:
        surface: A validated surface (:func:`fem_lb.geometry.read_surface`).
        k: Number of nonzero eigenpairs.
        comm: MPI communicator (default ``COMM_WORLD``).
        degree: Lagrange degree 1, 2 or 3.
        lumped: Lumped mass (Eq. 5) instead of the consistent one.
        **solve_kwargs: Passed to :meth:`LaplaceBeltrami.solve`.
    """
    t0 = time.perf_counter()
    lb = LaplaceBeltrami(surface, default_comm(comm), degree=degree, lumped=lumped)
    spec = lb.solve(k, **solve_kwargs)
    spec.seconds = time.perf_counter() - t0
    return spec
