"""Independent SciPy reference for Laplace--Beltrami eigenpairs of a triangle surface.

Used only by the tests as a basis provider (the production SLEPc solver lives in
``fem_lb``). P1 finite elements: cotangent stiffness matrix

.. math:: K_{ij} = -\\tfrac12 (\\cot\\alpha_{ij} + \\cot\\beta_{ij}), \\qquad
          K_{ii} = -\\sum_{j\\ne i} K_{ij},

and the consistent mass matrix :math:`M_{ij} = |T|/12\\,(1 + \\delta_{ij})` summed over the
triangles :math:`T`. The generalised problem :math:`K\\varphi = \\lambda M \\varphi` is solved with
``scipy.sparse.linalg.eigsh`` in shift-invert mode (:math:`\\sigma = -0.01`); the zero mode is
dropped and the returned eigenvectors are re-orthonormalised in the :math:`M` inner product.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def cotan_laplacian(
    vertices: np.ndarray, triangles: np.ndarray
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Assemble the P1 cotangent stiffness and consistent mass matrices.

    Args:
        vertices: Vertex positions, shape ``(n, 3)``.
        triangles: Triangle vertex indices, shape ``(t, 3)``.

    Returns:
        ``(K, M)``: symmetric ``(n, n)`` CSR matrices (stiffness, consistent mass).
    """
    x = np.asarray(vertices, dtype=float)
    tri = np.asarray(triangles, dtype=np.intp)
    n = x.shape[0]
    p = x[tri]  # (t, 3, 3)
    rows, cols, kval = [], [], []
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    for k in range(3):
        i, j, o = k, (k + 1) % 3, (k + 2) % 3
        u = p[:, i] - p[:, o]
        v = p[:, j] - p[:, o]
        cot = np.einsum("ij,ij->i", u, v) / np.linalg.norm(np.cross(u, v), axis=1)
        rows += [tri[:, i], tri[:, j]]
        cols += [tri[:, j], tri[:, i]]
        kval += [-0.5 * cot, -0.5 * cot]
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    k_off = sp.coo_matrix((np.concatenate(kval), (r, c)), shape=(n, n)).tocsr()
    k_mat = k_off - sp.diags(np.asarray(k_off.sum(axis=1)).ravel())
    mi = np.repeat(tri, 3, axis=1).ravel()
    mj = np.tile(tri, (1, 3)).ravel()
    local = (np.ones((3, 3)) + np.eye(3)).ravel() / 12.0
    mval = (area[:, None] * local[None, :]).ravel()
    m_mat = sp.coo_matrix((mval, (mi, mj)), shape=(n, n)).tocsr()
    return k_mat.tocsr(), m_mat


def lb_eigenpairs(
    vertices: np.ndarray, triangles: np.ndarray, m: int, sigma: float = -0.01
) -> tuple[np.ndarray, np.ndarray, sp.csr_matrix]:
    """Leading non-zero Laplace--Beltrami eigenpairs (reference implementation).

    Args:
        vertices: Vertex positions, shape ``(n, 3)``.
        triangles: Triangle vertex indices, shape ``(t, 3)``; a closed connected surface.
        m: Number of non-constant eigenpairs to return.
        sigma: Shift for shift-invert mode.

    Returns:
        ``(lam, phi, M)`` with ``lam`` of shape ``(m,)`` ascending and positive, ``phi`` of
        shape ``(n, m)`` with :math:`\\varphi^T M \\varphi = I`, and the consistent mass matrix.
    """
    k_mat, m_mat = cotan_laplacian(vertices, triangles)
    n = k_mat.shape[0]
    v0 = np.ones(n)  # deterministic start vector
    lam, phi = spla.eigsh(k_mat, k=m + 1, M=m_mat, sigma=sigma, which="LM", v0=v0)
    order = np.argsort(lam)
    lam, phi = lam[order][1:], phi[:, order][:, 1:]
    gram = phi.T @ (m_mat @ phi)
    chol = np.linalg.cholesky(0.5 * (gram + gram.T))
    phi = np.linalg.solve(chol, phi.T).T  # phi L^{-T}
    return lam, phi, m_mat
