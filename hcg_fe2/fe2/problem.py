# SPDX-License-Identifier: MIT
"""The DOLFINx macro problem of FE²: P1 (or P2) displacement, quadrature stress/tangent, MUMPS solves.

Owns the macro-scale discretisation of docs/fe2.md, 'Macro problem', on DOLFINx 0.5.2:

* P1 vector displacement ``u`` (mm) on linear tetrahedra, quadrature degree 1, i.e. one Gauss
  point (one material point / RVE) per cell; or, with ``degree = 2``, P2 displacement and
  quadrature degree 2, four Gauss points per cell (the points of a cell are consecutive);
  quadrature functions ``σ_q`` (6, Mandel) and ``C_q`` (36, row-major) filled by the
  Gauss-point material (``hcg_fe2.fe2.material``);
* residual ``R = ∫ σ_q · ε_M(v) dx_q`` and tangent ``J = ∫ (C_q ε_M(du)) · ε_M(v) dx_q`` with
  quadrature metadata matching the elements;
* strains evaluated with ``fem.Expression`` on **owned cells only**, after
  ``u.x.scatter_forward()`` (ghost DOFs of u are read by owned cells); ghost-cell quadrature
  values are never assembled and are left untouched;
* displacement control: Dirichlet conditions ``u_c = value + λ · load`` (mm) on named
  surfaces, linear in the load factor λ; lifting makes the first Newton correction of a step
  move the prescribed DOFs onto their new values;
* reaction forces (N) on named surfaces from the assembled internal-force vector (force of
  the supports on the specimen), and mean displacements of the surfaces;
* a PETSc KSP under the options prefix ``hcg_fe2_macro_`` (default ``preonly`` + LU with
  MUMPS; any ``-hcg_fe2_macro_*`` PETSc option overrides it);
* cell averages (DG0; the mean over a cell's points) of stress, strain and the material's scalar fields for output
  (Quadrature functions are never written: the 0.5.2 XDMF writer crashes on them);
* couplings between the Gauss points of a cell that a material reports
  (``material.cell_coupling()``, the embedded steel of ``hcg_fe2.fe2.embedded_steel``):
  assembled by hand on the free DOFs, with their lifting, from the cells' strain operators
  (:meth:`MacroProblem.strain_operators`).

The Newton loop with cut-backs is in ``hcg_fe2.fe2.newton``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.mandel import SQRT2, mandel_to_tensor_rows

# dolfinx, ufl, basix, petsc4py and mpi4py are imported inside the functions that use them:
# importing them initializes MPI and PETSc, and the records of this module (Dirichlet,
# COMPONENTS) are needed to resolve configurations before any of that.

log = logging.getLogger(__name__)

__all__ = ["Dirichlet", "AffineDisplacement", "MacroProblem", "KSP_PREFIX", "COMPONENTS", "POINTS_PER_CELL",
           "point_barycentric"]

KSP_PREFIX = "hcg_fe2_macro_"
#: Gauss points per tetrahedron of the macro problem for each displacement degree
#: (quadrature degree 1 for P1, 2 for P2: basix's default rules)
POINTS_PER_CELL = {1: 1, 2: 4}
#: Quadrature degree of the macro problem for each displacement degree: exact for σ·ε(v) with a
#: stress of the strain's degree
QUADRATURE_DEGREE = {1: 1, 2: 2}
COMPONENTS = {"ux": 0, "uy": 1, "uz": 2}


def quadrature_rule(degree: int):
    """(points (q, 3) on the reference tetrahedron, weights (q,)) of the macro problem for a
    displacement degree (:data:`POINTS_PER_CELL`)."""
    import basix

    if degree not in POINTS_PER_CELL:
        raise ValueError(f"degree must be one of {sorted(POINTS_PER_CELL)}, got {degree!r}")
    return basix.make_quadrature(basix.CellType.tetrahedron, QUADRATURE_DEGREE[degree])


def point_barycentric(degree: int, n_cells: int = 1) -> np.ndarray:
    """(n_cells × q, 4) barycentric coordinates (λ0..λ3, on the cell's vertices in geometry order)
    of the Gauss points of ``n_cells`` cells in point order: point q of cell c is at Σ_v λ_qv x_cv."""
    xi, _ = quadrature_rule(degree)
    return np.tile(np.column_stack([1.0 - xi.sum(axis=1), xi]), (int(n_cells), 1))


@dataclass(frozen=True)
class Dirichlet:
    """Prescribed displacement component on a named surface: ``u_c = value + λ · load`` (mm).

    Attributes:
        surface: surface name of the macro mesh (``bottom``, ``xmin``, ...).
        component: 0, 1 or 2 (x, y, z).
        value: displacement at λ = 0, mm.
        load: displacement per unit load factor, mm.
    """

    surface: str
    component: int
    value: float = 0.0
    load: float = 0.0


@dataclass(frozen=True)
class AffineDisplacement:
    """All three components prescribed on a surface by an affine field: ``u = (H0 + λ H) x`` (mm).

    Attributes:
        surface: surface name.
        gradient: (3, 3) displacement gradient per unit load factor H (row i = ∂u_i/∂x).
        gradient0: (3, 3) gradient at λ = 0 (default 0).
    """

    surface: str
    gradient: tuple
    gradient0: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def eps_mandel(w):
    """UFL Mandel strain vector (11, 22, 33, √2·23, √2·13, √2·12) of a displacement."""
    import ufl

    e = ufl.sym(ufl.grad(w))
    return ufl.as_vector([e[0, 0], e[1, 1], e[2, 2], SQRT2 * e[1, 2], SQRT2 * e[0, 2], SQRT2 * e[0, 1]])


class MacroProblem:
    """Macro FE² problem on a distributed mesh (all methods collective unless noted).

    Args:
        macro_mesh: :class:`hcg_fe2.fe2.mesh.MacroMesh`.
        material_factory: ``(n_points, global_index) -> GaussPointMaterial`` for the owned
            Gauss points of this rank (global_index = partition-independent cell ids).
        dirichlet: list of :class:`Dirichlet` / :class:`AffineDisplacement`.
        reaction_surfaces: surfaces whose reactions and mean displacements are reported
            (default: every surface with a Dirichlet condition, in order of appearance).
        ksp_options: extra PETSc options (without the prefix), e.g. ``{"ksp_type": "gmres"}``.
        degree: polynomial degree of u, 1 (one Gauss point per cell, the default) or 2 (four).
            The material factory gets ``n_points = points_per_cell × owned cells`` and the
            partition-independent point ids ``points_per_cell × cell id + q``.

    Attributes:
        mesh, V, u, sig_q, C_q, points_per_cell, n_points (owned Gauss points), global_index,
        material, timers {"strain", "material", "assemble", "solve"} (s, this rank).
    """

    def __init__(self, macro_mesh, material_factory, dirichlet, reaction_surfaces=None, ksp_options=None,
                 degree: int = 1):
        if degree not in POINTS_PER_CELL:
            raise InputError(f"MacroProblem: degree = {degree!r} must be 1 (P1, one Gauss point per cell) "
                             f"or 2 (P2, four)")
        self.degree = int(degree)
        self.macro_mesh = macro_mesh
        self.mesh, self.comm = macro_mesh.mesh, macro_mesh.mesh.comm
        self._build_spaces()
        self._build_dirichlet(dirichlet)
        self._build_reaction_surfaces(reaction_surfaces)
        self._build_linear_solver(ksp_options)
        self._build_material(material_factory)
        self.set_load(0.0)

    # ------------------------------------------------------------------ set-up
    def _build_spaces(self) -> None:
        """P1/P2 displacement, quadrature spaces of σ_q and C_q, residual/Jacobian forms, strain expression."""
        import ufl

        from dolfinx import fem

        msh = self.mesh
        tdim = msh.topology.dim
        cmap = msh.topology.index_map(tdim)
        self.n_owned_cells = cmap.size_local
        self.owned_cells = np.arange(self.n_owned_cells, dtype=np.int32)
        self.V = fem.VectorFunctionSpace(msh, ("CG", self.degree))
        cell = msh.ufl_cell()
        qdeg = QUADRATURE_DEGREE[self.degree]
        qpts, _ = quadrature_rule(self.degree)
        qe_sig = ufl.VectorElement("Quadrature", cell, degree=qdeg, dim=6, quad_scheme="default")
        qe_tan = ufl.TensorElement("Quadrature", cell, degree=qdeg, shape=(6, 6), quad_scheme="default")
        self.Q_sig, self.Q_tan = fem.FunctionSpace(msh, qe_sig), fem.FunctionSpace(msh, qe_tan)
        self.points_per_cell = qpts.shape[0]
        if self.points_per_cell != POINTS_PER_CELL[self.degree]:
            raise RuntimeError(f"unexpected quadrature rule of degree {qdeg}: {self.points_per_cell} points")
        self.n_points = self.n_owned_cells * self.points_per_cell
        layout = self.Q_sig.dofmap.list.array[:self.n_points]
        if (self.Q_sig.dofmap.index_map.size_local != self.n_points or self.Q_sig.dofmap.index_map_bs != 6
                or not np.array_equal(layout, np.arange(self.n_points))):
            raise RuntimeError("unexpected quadrature-space layout (owned cells first, their points consecutive, bs 6)")
        ppc = self.points_per_cell
        self.global_index = (ppc * self.macro_mesh.global_cell_index()[:, None] + np.arange(ppc)).ravel()
        self.u = fem.Function(self.V, name="displacement_mm")
        self.sig_q = fem.Function(self.Q_sig, name="stress_q")
        self.C_q = fem.Function(self.Q_tan, name="tangent_q")
        v, du = ufl.TestFunction(self.V), ufl.TrialFunction(self.V)
        dxq = ufl.Measure("dx", domain=msh, metadata={"quadrature_degree": qdeg, "quadrature_scheme": "default"})
        self.F_form = fem.form(ufl.inner(self.sig_q, eps_mandel(v)) * dxq)
        self.J_form = fem.form(ufl.inner(ufl.dot(self.C_q, eps_mandel(du)), eps_mandel(v)) * dxq)
        self.eps_expr = fem.Expression(eps_mandel(self.u), qpts)
        self._bs = self.V.dofmap.index_map_bs
        self.n_owned_dofs = self.V.dofmap.index_map.size_local * self._bs
        self.n_cells_local = cmap.size_local + cmap.num_ghosts
        self._bc_mask_cache = None
        self._strain_operator_cache = None
        self._lift_scratch = None

    def _build_dirichlet(self, dirichlet) -> None:
        """Boundary conditions: a constant per component condition, a function per affine one."""
        from petsc4py import PETSc

        from dolfinx import fem

        self.dirichlet = list(dirichlet)
        fdim = self.mesh.topology.dim - 1
        self._bc_constants, self.bcs = [], []
        self._affine = []
        for d in self.dirichlet:
            if isinstance(d, AffineDisplacement):
                facets = self.macro_mesh.surface_facets(d.surface)
                dofs = fem.locate_dofs_topological(self.V, fdim, facets)
                g = fem.Function(self.V)
                h0, h1 = np.array(d.gradient0, float), np.array(d.gradient, float)
                if h0.shape != (3, 3) or h1.shape != (3, 3):
                    raise InputError(f"affine displacement on {d.surface!r}: gradients must be 3 × 3")
                self._affine.append((g, h0, h1))
                self._bc_constants.append(None)
                self.bcs.append(fem.dirichletbc(g, dofs))
                continue
            if d.component not in (0, 1, 2):
                raise InputError(f"Dirichlet component {d.component!r} must be 0, 1 or 2")
            facets = self.macro_mesh.surface_facets(d.surface)
            sub = self.V.sub(d.component)
            dofs = fem.locate_dofs_topological(sub, fdim, facets)
            c = fem.Constant(self.mesh, PETSc.ScalarType(d.value))
            self._bc_constants.append(c)
            self.bcs.append(fem.dirichletbc(c, dofs, sub))
        if self.comm.allreduce(sum(b.dof_indices()[1] for b in self.bcs)) == 0:
            raise InputError("the Dirichlet conditions prescribe no DOF (empty surfaces?)")

    def _build_reaction_surfaces(self, reaction_surfaces) -> None:
        """Owned node blocks of every reported surface (default: the Dirichlet surfaces)."""
        from petsc4py import PETSc

        from dolfinx import fem

        if reaction_surfaces is None:
            reaction_surfaces = list(dict.fromkeys(d.surface for d in self.dirichlet))
        self.reaction_surfaces = list(reaction_surfaces)
        bs = self._bs
        fdim = self.mesh.topology.dim - 1
        self._surface_blocks = {}
        marker = self.u.vector.duplicate()
        for name in self.reaction_surfaces:
            # a rank may own a node of a surface facet that only a neighbour sees: mark the
            # located blocks (owned and ghost), add the marks onto the owners
            blocks = fem.locate_dofs_topological(self.V, fdim, self.macro_mesh.surface_facets(name))
            with marker.localForm() as loc:
                loc.set(0.0)
                loc.array[bs * blocks] = 1.0
            marker.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
            blocks = np.flatnonzero(marker.getArray(readonly=True)[0::bs] > 0.0).astype(np.int32)
            n_glob = self.comm.allreduce(blocks.size)
            if n_glob == 0:
                raise InputError(f"surface {name!r} has no nodes")
            self._surface_blocks[name] = (blocks, n_glob)
        marker.destroy()

    def _build_linear_solver(self, ksp_options) -> None:
        """Matrix, vectors and the KSP under ``KSP_PREFIX`` (user PETSc options take precedence)."""
        from petsc4py import PETSc

        import dolfinx.fem.petsc as fpetsc

        self.A = fpetsc.create_matrix(self.J_form)
        self.b = fpetsc.create_vector(self.F_form)
        self.b_int = self.b.duplicate()
        self.du = self.u.vector.copy()
        self.ksp = PETSc.KSP().create(self.comm)
        self.ksp.setOptionsPrefix(KSP_PREFIX)
        opts = PETSc.Options()
        defaults = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
        defaults.update(ksp_options or {})
        added = []
        for k, val in defaults.items():
            if not opts.hasName(KSP_PREFIX + k):  # options given by the user take precedence
                opts[KSP_PREFIX + k] = val
                added.append(KSP_PREFIX + k)
        self.ksp.setOperators(self.A)
        self.ksp.setFromOptions()
        for k in added:  # do not leak this problem's defaults into the next one
            opts.delValue(k)
        self._fpetsc, self._PETSc = fpetsc, PETSc

    def _build_material(self, material_factory) -> None:
        """The Gauss-point material of the owned points, committed solution and counters."""
        self.material = material_factory(self.n_points, self.global_index.copy())
        if self.material.n_points != self.n_points:
            raise RuntimeError("the material factory returned a material of the wrong size")
        self.u_committed = self.u.x.array.copy()
        self.load_factor = 0.0
        self.last_strain = np.zeros((self.n_points, 6))
        self.timers = {"strain": 0.0, "material": 0.0, "assemble": 0.0, "solve": 0.0}
        self.n_material_calls = 0
        self._dg0 = None
        self._node_coordinates = None      # (nodes, 3) of the P1 space, for reaction_moments

    # ------------------------------------------------------------------ load
    def set_load(self, lam: float) -> None:
        """Set the Dirichlet values for load factor λ (the solution is not touched)."""
        self.load_factor = float(lam)
        for d, c in zip(self.dirichlet, self._bc_constants):
            if c is not None:
                c.value = d.value + lam * d.load
        for g, h0, h1 in self._affine:
            h = h0 + lam * h1
            g.interpolate(lambda x: h @ x)
            g.x.scatter_forward()

    # ------------------------------------------------------------------ material
    def strain(self) -> np.ndarray:
        """(n_points, 6) Mandel strain at the owned Gauss points (scatters u first)."""
        t0 = time.perf_counter()
        self.u.x.scatter_forward()
        e = self.eps_expr.eval(self.owned_cells).reshape(self.n_points, 6)
        self.timers["strain"] += time.perf_counter() - t0
        return e

    def update_material(self) -> tuple[bool, int]:
        """Evaluate the material at the current u and fill σ_q, C_q (owned part).

        Returns:
            (all points ok on all ranks, number of failed points over all ranks).
        """
        from mpi4py import MPI

        eps = self.strain()
        self.last_strain = eps
        t0 = time.perf_counter()
        failed = 0
        try:
            r = self.material.update(eps)
            failed = int(np.count_nonzero(~r.ok))
            if failed == 0:
                if not (np.all(np.isfinite(r.stress)) and np.all(np.isfinite(r.tangent))):
                    failed = max(1, int(np.count_nonzero(~np.isfinite(r.stress).all(axis=1))))
                else:
                    self.sig_q.x.array[:6 * self.n_points] = r.stress.ravel()
                    self.C_q.x.array[:36 * self.n_points] = r.tangent.ravel()
        except Exception as exc:  # any rank failing must not leave the others waiting
            log.warning("material update failed on rank %d: %s", self.comm.rank, exc)
            failed = max(failed, 1) if self.n_points else 1
        self.timers["material"] += time.perf_counter() - t0
        self.n_material_calls += 1
        failed = self.comm.allreduce(failed, op=MPI.SUM)
        if failed:      # say why (the first reason a rank's material gives, e.g. an RVE's)
            reasons = [r for r in self.comm.allgather(self.material.last_failure) if r]
            if reasons:
                log.info("    %d Gauss point(s) failed; %s", failed, reasons[0])
        return failed == 0, failed

    # ------------------------------------------------------------------ assembly and solve
    def assemble(self) -> dict:
        """Assemble J and R (lifting, BC rows = u − g); return residual norms.

        Returns:
            {"free": |R| over the free DOFs (N), "bc": |u − g| over the prescribed DOFs (mm)}.
        """
        fpetsc, PETSc = self._fpetsc, self._PETSc
        t0 = time.perf_counter()
        self.A.zeroEntries()
        fpetsc.assemble_matrix(self.A, self.J_form, bcs=self.bcs)
        coupling = self._point_couplings()
        if coupling is not None:
            self._add_point_couplings(*coupling)
        self.A.assemble()
        with self.b.localForm() as bl:
            bl.set(0.0)
        fpetsc.assemble_vector(self.b, self.F_form)
        with self.b.localForm() as bl, self.b_int.localForm() as il:  # owned + ghost contributions
            il.array[:] = bl.array
        self.b_int.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.apply_lifting(self.b, [self.J_form], bcs=[self.bcs], x0=[self.u.vector], scale=-1.0)
        if coupling is not None:
            self._lift_point_couplings(*coupling)
        self.b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
        fpetsc.set_bc(self.b, self.bcs, self.u.vector, -1.0)
        total = self.b.norm()
        r_free = self.b.copy()
        fpetsc.set_bc(r_free, self.bcs, self.u.vector, 0.0)
        free = r_free.norm()
        r_free.destroy()
        self.timers["assemble"] += time.perf_counter() - t0
        return {"free": float(free), "bc": float(math.sqrt(max(total ** 2 - free ** 2, 0.0)))}

    # couplings between the Gauss points of a cell (embedded steel: hcg_fe2.fe2.embedded_steel)
    def _point_couplings(self):
        """``(cells, dofs (u, n_e), K (u, n_e, n_e))`` of the material's couplings between the points
        of a cell (``material.cell_coupling()``, blocks q ≠ r; u = 0 on a rank without any), or None
        for a material without couplings. The same on every rank (the matrix flush and the
        lifting are collective)."""
        get = getattr(self.material, "cell_coupling", None)
        if get is None:
            return None
        blocks = get()
        ppc = self.points_per_cell
        cells, M = blocks if blocks is not None else (np.zeros(0, np.int64), np.zeros((0, ppc, ppc, 6, 6)))
        M = np.array(M, float, copy=True)
        q = np.arange(M.shape[1])
        M[:, q, q] = 0.0                     # the diagonal blocks are in the points' tangents
        B = self.strain_operators(cells)     # (u, q, 6, n_e)
        K = np.einsum("uqia,uqrij,urjb->uab", B, M, B, optimize=True)   # 9× faster than the plain sum
        nodes = self.V.dofmap.list.array.reshape(self.n_cells_local, -1)[cells]
        dofs = (self._bs * nodes[:, :, None] + np.arange(self._bs)).reshape(len(cells), self._bs * nodes.shape[1])
        return cells, dofs, K

    def _add_point_couplings(self, cells, dofs, K) -> None:
        """Add K to the matrix on the free DOFs (the assembler already set the prescribed rows and
        columns to those of the identity)."""
        PETSc = self._PETSc
        self.A.assemblyBegin(PETSc.Mat.AssemblyType.FLUSH)
        self.A.assemblyEnd(PETSc.Mat.AssemblyType.FLUSH)
        idx = np.where(self._bc_mask()[dofs], -1, dofs).astype(PETSc.IntType)
        for e in range(len(cells)):
            self.A.setValuesLocal(idx[e], idx[e], K[e], addv=PETSc.InsertMode.ADD_VALUES)

    def _lift_point_couplings(self, cells, dofs, K) -> None:
        """Lifting of the couplings: b += K (g − u) on the prescribed columns (as apply_lifting for
        the forms), before the reverse scatter of b."""
        PETSc = self._PETSc
        if self._lift_scratch is None:     # a vector of its own: du is still needed by backtrack()
            self._lift_scratch = self.u.vector.duplicate()
        z = self._lift_scratch
        with z.localForm() as zl:
            zl.set(0.0)
        self._fpetsc.set_bc(z, self.bcs, self.u.vector, 1.0)          # g − u on the owned prescribed DOFs
        z.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        with z.localForm() as zl:
            ze = zl.array[dofs]
        if np.any(ze != 0.0):
            with self.b.localForm() as bl:
                np.add.at(bl.array, dofs, np.einsum("uab,ub->ua", K, ze))

    def _bc_mask(self) -> np.ndarray:
        """(local DOFs incl. ghosts,) True at the prescribed DOFs."""
        if self._bc_mask_cache is None:
            mask = np.zeros(self.u.x.array.size, bool)
            for bc in self.bcs:
                mask[bc.dof_indices()[0]] = True
            self._bc_mask_cache = mask
        return self._bc_mask_cache

    def strain_operators(self, cells) -> np.ndarray:
        """(k, q, 6, n_e) Mandel strain at the Gauss points of local cells per displacement DOF of the
        cell (n_e = 3 × nodes, node-major as in the dofmap), for affine cells: B_q u_e = ε_q."""
        import basix

        cells = np.asarray(cells, np.int32)
        key = cells.tobytes()
        if self._strain_operator_cache is not None and self._strain_operator_cache[0] == key:
            return self._strain_operator_cache[1]
        xi, _ = quadrature_rule(self.degree)
        el = basix.create_element(basix.ElementFamily.P, basix.CellType.tetrahedron, self.degree,
                                  basix.LagrangeVariant.equispaced)
        G = np.transpose(el.tabulate(1, xi)[1:, :, :, 0], (1, 2, 0))      # (q, a, 3) reference gradients
        X = self.mesh.geometry.x[self.mesh.geometry.dofmap.array.reshape(-1, 4)[cells]]
        J = np.transpose(X[:, 1:] - X[:, :1], (0, 2, 1))                  # dx/dξ
        dN = np.einsum("qaj,cjk->cqak", G, np.linalg.inv(J))              # (k, q, a, 3) physical gradients
        k, nq, na = dN.shape[:3]
        B = np.zeros((k, nq, 6, na, 3))
        for i in range(3):
            B[:, :, i, :, i] = dN[..., i]
        for row, (i, j) in zip((3, 4, 5), ((1, 2), (0, 2), (0, 1))):      # √2 ε_ij = (∂_j u_i + ∂_i u_j)/√2
            B[:, :, row, :, i] = dN[..., j] / SQRT2
            B[:, :, row, :, j] = dN[..., i] / SQRT2
        B = B.reshape(k, nq, 6, 3 * na)
        self._strain_operator_cache = (key, B)
        return B

    def solve_correction(self) -> float:
        """Solve ``J du = R`` and update ``u ← u − du``; return |du| (mm)."""
        t0 = time.perf_counter()
        self.ksp.solve(self.b, self.du)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise RuntimeError(f"macro linear solve failed (KSP reason {reason})")
        self.u.vector.axpy(-1.0, self.du)
        self.u.x.scatter_forward()
        self.timers["solve"] += time.perf_counter() - t0
        return float(self.du.norm())

    def backtrack(self, fraction: float) -> None:
        """Take back ``fraction`` of the last correction: ``u ← u + fraction·du``."""
        self.u.vector.axpy(float(fraction), self.du)
        self.u.x.scatter_forward()

    def norm_u(self) -> float:
        """|u| (Euclidean norm of the DOF vector, mm)."""
        return float(self.u.vector.norm())

    # ------------------------------------------------------------------ commit / restore
    def commit(self) -> None:
        """Commit the converged step: material ``advance()`` and u as committed displacement."""
        self.material.advance()
        self.u_committed = self.u.x.array.copy()

    def restore(self) -> None:
        """Discard the trial step: material ``revert()`` and u back to the committed one."""
        self.material.revert()
        self.u.x.array[:] = self.u_committed
        self.u.x.scatter_forward()

    # ------------------------------------------------------------------ results
    def reactions(self) -> dict:
        """{surface: (3,) force of the supports on the specimen, N} from the last assembly."""
        from mpi4py import MPI

        arr = self.b_int.getArray(readonly=True)
        out = {}
        for name, (blocks, _) in self._surface_blocks.items():
            f = np.array([arr[self._bs * blocks + c].sum() for c in range(3)])
            out[name] = self.comm.allreduce(f, op=MPI.SUM)
        return out

    def reaction_moments(self, points: dict) -> dict:
        """{surface: (3,) moment Σ (xᵢ − p) × fᵢ about ``points[surface]`` (mm) of the support forces
        on the specimen at the surface's nodes, N·mm}, from the last assembly (as :meth:`reactions`)."""
        from mpi4py import MPI

        arr = self.b_int.getArray(readonly=True)
        if self._node_coordinates is None:
            self._node_coordinates = self.V.tabulate_dof_coordinates()
        x = self._node_coordinates
        out = {}
        for name, p in points.items():
            blocks, _ = self._surface_blocks[name]
            f = np.stack([arr[self._bs * blocks + c] for c in range(3)], axis=1)
            m = np.cross(x[blocks] - np.asarray(p, float), f).sum(axis=0) if blocks.size else np.zeros(3)
            out[name] = self.comm.allreduce(m, op=MPI.SUM)
        return out

    def surface_displacements(self) -> dict:
        """{surface: (3,) mean nodal displacement, mm}."""
        from mpi4py import MPI

        x = self.u.x.array
        out = {}
        for name, (blocks, n_glob) in self._surface_blocks.items():
            s = np.array([x[self._bs * blocks + c].sum() for c in range(3)])
            out[name] = self.comm.allreduce(s, op=MPI.SUM) / n_glob
        return out

    def gather_by_global_cell(self, values) -> np.ndarray | None:
        """Gather per-owned-point values (n, ...) into global point order on rank 0 (else None):
        the order of the global cell ids, a cell's points consecutive."""
        parts = self.comm.gather((self.global_index, np.asarray(values)), root=0)
        if self.comm.rank != 0:
            return None
        gi = np.concatenate([p[0] for p in parts])
        vals = np.concatenate([p[1] for p in parts])
        out = np.zeros((self.macro_mesh.n_cells * self.points_per_cell,) + vals.shape[1:], vals.dtype)
        out[gi] = vals
        return out

    # ------------------------------------------------------------------ output fields
    def cell_functions(self) -> list:
        """DG0 functions of the committed state: stress and strain tensors, material scalars (the
        mean over each cell's Gauss points)."""
        from dolfinx import fem

        ppc = self.points_per_cell

        def per_cell(v):
            v = np.asarray(v, float)
            return v if ppc == 1 else v.reshape((-1, ppc) + v.shape[1:]).mean(axis=1)

        if self._dg0 is None:
            self._dg0 = (fem.TensorFunctionSpace(self.mesh, ("DG", 0)), fem.FunctionSpace(self.mesh, ("DG", 0)))
        Vt, Vs = self._dg0
        cells = self.owned_cells
        st = self.material.state()
        out = []
        for name, mandel in (("stress_MPa", st["Stress"]), ("strain", st["Strain"])):
            f = fem.Function(Vt, name=name)
            dofs = Vt.dofmap.list.array[cells]
            rows = mandel_to_tensor_rows(per_cell(mandel))
            for c in range(9):
                f.x.array[9 * dofs + c] = rows[:, c]
            f.x.scatter_forward()
            out.append(f)
        for name, vals in self.material.cell_fields().items():
            f = fem.Function(Vs, name=name)
            f.x.array[Vs.dofmap.list.array[cells]] = per_cell(vals)
            f.x.scatter_forward()
            out.append(f)
        return out

    def destroy(self) -> None:
        """Free the PETSc objects."""
        for obj in (self.ksp, self.A, self.b, self.b_int, self.du, self._lift_scratch):
            if obj is not None:
                obj.destroy()
