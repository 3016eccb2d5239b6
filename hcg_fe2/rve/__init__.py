# SPDX-License-Identifier: MIT
"""Periodic LDPM RVE: asymptotic-expansion homogenization with mixed control (issue 4).

Modules: ``operators`` (DOF map, facet operators, sparse assembly, elastic factorization),
``linear_solvers`` (SuperLU/MUMPS sparse LU backends), ``facet_update`` (the facet law over
implicit increments), ``solver`` (:class:`PeriodicRVESolver`:
pure ``update``, ``advance``/``revert``), ``batch`` (:class:`BatchRVE`, many RVEs on one
geometry), ``mixed`` (mixed strain/stress control and loading paths), ``run`` (the
``hcg-fe2 rve`` runner). Units mm, N, MPa; Mandel order (11, 22, 33, 23, 13, 12).
"""
