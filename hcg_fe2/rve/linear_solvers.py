# SPDX-License-Identifier: MIT
"""Sparse LU backends of the periodic RVE: SuperLU (scipy) and MUMPS (petsc4py, sequential).

LU for tangents: K_ff loses symmetry and definiteness once facets soften. The elastic K_ff is
symmetric positive definite, and MUMPS factorizes it by Cholesky (``spd=True``). Both backends have
the same interface, ``solve(rhs)`` for (n,) or (n, k) right-hand sides and ``nnz_factors``;
:func:`make_factorization` picks one. Used by ``hcg_fe2.rve.operators`` (the elastic
factorization) and ``hcg_fe2.rve.solver`` (Newton and tangent factorizations).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hcg_fe2.errors import InputError

__all__ = ["SparseLU", "MumpsLU", "make_factorization", "have_mumps"]


class SparseLU:
    """Sparse LU factorization (SuperLU via scipy) of a CSC matrix, reusable for many solves.

    LU with threshold pivoting and a symmetric-mode ordering (``MMD_AT_PLUS_A``) suited to the
    structurally symmetric RVE matrix; works for the non-symmetric/indefinite tangents of
    softening states.

    Args:
        matrix: ``scipy.sparse`` square matrix (converted to CSC).
    """

    def __init__(self, matrix):
        a = matrix.tocsc() if not sp.isspmatrix_csc(matrix) else matrix
        self.shape = a.shape
        self._lu = spla.splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                             options={"SymmetricMode": True})
        self.nnz_factors = int(self._lu.L.nnz + self._lu.U.nnz)

    def solve(self, rhs) -> np.ndarray:
        """Solve ``A x = rhs`` for (n,) or (n, k) right-hand sides."""
        return self._lu.solve(np.asarray(rhs, dtype=np.float64))


def make_factorization(matrix, backend: str = "auto", spd: bool = False):
    """Sparse LU (or Cholesky) of ``matrix`` with the chosen backend.

    Args:
        matrix: square ``scipy.sparse`` matrix.
        backend: ``"mumps"`` (petsc4py, sequential), ``"superlu"`` (scipy) or ``"auto"``
            (MUMPS if available: 2–3× faster factorizations on RVE matrices, see
            benchmarks/bench_rve.py; else SuperLU).
        spd: the matrix is symmetric positive definite (the elastic RVE stiffness with its
            fixed node): MUMPS then computes a Cholesky factorization, half the factor memory
            and about half the time per solve of LU. SuperLU has no Cholesky and ignores it.

    Returns:
        An object with ``solve(rhs)`` for (n,) or (n, k) right-hand sides.
    """
    if backend == "mumps" or (backend == "auto" and have_mumps()):
        return MumpsLU(matrix, spd=spd)
    return SparseLU(matrix)


_MUMPS = None


def have_mumps() -> bool:
    """True if petsc4py is importable and its PETSc has MUMPS (checked once per process)."""
    global _MUMPS
    if _MUMPS is None:
        try:  # optional dependency, imported on first use (PETSc initializes on import)
            from petsc4py import PETSc

            _MUMPS = bool(PETSc.Sys.hasExternalPackage("mumps"))
        except ImportError:  # pragma: no cover
            _MUMPS = False
    return _MUMPS


class MumpsLU:
    """Sparse LU with MUMPS through petsc4py (sequential), same interface as ``SparseLU``.

    A matrix from ``RVEOperators.csc`` (symmetric pattern, attribute ``csr_order``) is handed
    over without conversion: its CSC index arrays are also its CSR index arrays, and its CSR
    data are ``data[csr_order]`` (one gather). Any other matrix is converted to CSR.

    Several right-hand sides (n, k > 1) are solved in one MUMPS call (``MatMatSolve``, the factors are read once: ≈ 4× faster than k single solves
    for the 6 columns of K_fM on a ~200-particle RVE).
    """

    def __init__(self, matrix, spd: bool = False):
        from petsc4py import PETSc  # optional dependency (checked by have_mumps)

        if not have_mumps():
            raise InputError("backend = 'mumps' needs petsc4py with MUMPS")
        order = getattr(matrix, "csr_order", None) if sp.isspmatrix_csc(matrix) else None
        if order is not None:
            indptr, indices, data = matrix.indptr, matrix.indices, matrix.data[order]
        else:
            a = sp.csr_matrix(matrix)
            a.sort_indices()
            indptr, indices, data = a.indptr, a.indices, a.data
        self.shape = matrix.shape
        self._mat = PETSc.Mat().createAIJ(size=self.shape, csr=(indptr.astype(PETSc.IntType),
                                                                indices.astype(PETSc.IntType), data),
                                          comm=PETSc.COMM_SELF)
        self._mat.assemble()
        if spd:
            self._mat.setOption(PETSc.Mat.Option.SYMMETRIC, True)
            self._mat.setOption(PETSc.Mat.Option.SPD, True)
        ksp = PETSc.KSP().create(PETSc.COMM_SELF)
        ksp.setOperators(self._mat)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("cholesky" if spd else "lu")
        pc.setFactorSolverType("mumps")
        ksp.setUp()                         # symbolic + numeric factorization
        self._ksp = ksp
        self._factor = pc.getFactorMatrix()
        self._b, self._x = self._mat.createVecLeft(), self._mat.createVecRight()
        try:
            self.nnz_factors = int(self._factor.getMumpsInfog(29))
        except Exception:  # pragma: no cover - older petsc4py
            self.nnz_factors = -1

    def __del__(self):
        # petsc4py does not free the MUMPS factors when the Python objects die: destroy explicitly
        for name in ("_factor", "_ksp", "_mat", "_b", "_x"):
            obj = getattr(self, name, None)
            if obj is not None:
                try:
                    obj.destroy()
                except Exception:  # pragma: no cover - interpreter shutdown
                    pass

    def solve(self, rhs) -> np.ndarray:
        r = np.asarray(rhs, dtype=np.float64)
        cols = r.reshape(self.shape[0], -1)
        if cols.shape[1] > 1:
            return self._solve_many(cols).reshape(r.shape)
        self._b.setArray(np.ascontiguousarray(cols[:, 0]))
        self._ksp.solve(self._b, self._x)
        return self._x.getArray().copy().reshape(r.shape)

    def _solve_many(self, cols) -> np.ndarray:
        """(n, k) solutions of A X = B for the (n, k) right-hand sides B (one MatMatSolve)."""
        from petsc4py import PETSc  # optional dependency (checked by have_mumps)

        b = PETSc.Mat().createDense(cols.shape, array=np.asfortranarray(cols), comm=PETSc.COMM_SELF)
        x = PETSc.Mat().createDense(cols.shape, comm=PETSc.COMM_SELF)
        x.setUp()
        b.assemble()
        x.assemble()
        try:
            self._factor.matSolve(b, x)
            return np.array(x.getDenseArray(), dtype=np.float64, order="C")
        finally:
            b.destroy()
            x.destroy()
