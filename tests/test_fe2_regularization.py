# SPDX-License-Identifier: MIT
"""Crack band regularization of RVE-backed macro cells (docs/fe2.md, "Objective softening").

RVE-level checks on the smallest admissible RVE of the benchmark mix (L = 4 da = 48 mm, 77
particles): two points of one :class:`RVEMaterial`, ℓt factors 1 and 1/2 (a cell of size
h = 2L), driven in uniaxial strain E11 far into softening.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.errors import InputError
from hcg_fe2.fe2.regularization import (cell_sizes, check_regularization, length_scale_factors, max_cell_size)
from hcg_fe2.fe2.rve_material import RVELibrary, RVEMaterial
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.ldpm.facet_law import facet_damage
from hcg_fe2.ldpm.material import get_material, TENSILE_LENGTH_GUARD
from hcg_fe2.rve.solver import PeriodicRVESolver
from hcg_fe2.rve.spec import RVESpec

MAT = get_material("A")
L = 48.0
#: E11 of the uniaxial-strain path: fine steps through the elastic limit, then to 14× the peak strain.
STRAINS = np.r_[np.linspace(5e-6, 8e-5, 16), np.linspace(1.2e-4, 6e-4, 13), np.linspace(8e-4, 5e-3, 22)]


@pytest.fixture(scope="module")
def spec():
    return RVESpec(mix=get_mix("benchmark"), material=MAT, box_length=L, seed=1, realizations=1,
                   solver={"backend": "superlu"})


@pytest.fixture(scope="module")
def tension(spec):
    """Points 0 (ℓt) and 1 (ℓt/2) of one RVEMaterial along STRAINS: per increment σ11 and the
    dissipation density (MPa) of each point, and the max facet damage of point 0."""
    m = RVEMaterial(RVELibrary(spec), 2, np.array([0, 1]), length_scale=[1.0, 0.5])
    sig, diss, dmg = [], [], []
    for e in STRAINS:
        strain = np.zeros((2, 6))
        strain[:, 0] = e
        r = m.update(strain)
        assert r.ok.all(), f"RVE failed at E11 = {e:g}"
        m.advance()
        sig.append(r.stress[:, 0])
        diss.append([m.solver(p).committed.dissipated_energy / m.solver(p).ops.volume for p in (0, 1)])
        f = m.solver(0).committed.facets
        dmg.append(float(facet_damage(f.strain, f.stress, MAT.normal_modulus, MAT.shear_normal_coupling).max()))
    return m, np.array(sig), np.array(diss), np.array(dmg)


def test_cell_size_and_factors():
    a = 30.0
    regular = np.array([[[0, 0, 0], [a, 0, 0], [a / 2, a * np.sqrt(3) / 2, 0],
                         [a / 2, a * np.sqrt(3) / 6, a * np.sqrt(2.0 / 3.0)]]])
    corner = np.array([[[0, 0, 0], [a, 0, 0], [0, a, 0], [0, 0, a]]])        # V = a³/6
    assert cell_sizes(regular)[0] == pytest.approx(a, rel=1e-12)
    assert cell_sizes(corner)[0] == pytest.approx(np.cbrt(np.sqrt(2.0)) * a, rel=1e-12)
    assert np.array_equal(length_scale_factors("none", L, [10.0, 100.0]), [1.0, 1.0])
    assert np.allclose(length_scale_factors("crack_band", L, [24.0, 96.0]), [2.0, 0.5], rtol=1e-15)
    with pytest.raises(InputError, match="material.regularization = 'smeared' is unknown; allowed: none, crack_band"):
        check_regularization("smeared")


def test_per_point_material_shares_elastic_operators(tension, spec):
    m = tension[0]
    s0, s1 = m.solver(0), m.solver(1)
    assert s0.material is spec.material
    assert s1.material.tensile_characteristic_length == 0.5 * MAT.tensile_characteristic_length
    assert s1.material.replace(tensile_characteristic_length=MAT.tensile_characteristic_length) == MAT
    assert s0.elastic_ops is s1.elastic_ops                       # one factorization for both
    assert m.library.scaled_material(0.5) is s1.material          # one material per factor
    # the point's RVE is a stand-alone RVE with the scaled material (same path, past the peak)
    alone = PeriodicRVESolver(s1.ops, MAT.replace(tensile_characteristic_length=250.0), m.options)
    k = int(np.argmax(tension[1][:, 1])) + 2
    for j in range(k + 1):
        e = np.zeros(6)
        e[0] = STRAINS[j]
        r = alone.update(e)
        assert r.converged
        alone.advance()
    assert r.stress[0] > 0 and abs(r.stress[0] - tension[1][k, 1]) <= 1e-12 * abs(r.stress[0])


def test_pre_peak_identity_until_facet_softening(tension):
    _, sig, _, dmg = tension
    intact = dmg <= 1e-9                         # no facet of the ℓt RVE has left its elastic line
    n = int(np.argmin(intact))
    assert n >= 3 and intact[:n].all()
    rel = np.abs(sig[:n, 1] - sig[:n, 0]) / np.abs(sig[:n, 0])
    print(f"\nidentical up to E11 = {STRAINS[n - 1]:.1e} ({n} increments, max rel. diff {rel.max():.1e}); "
          f"first facet softening by E11 = {STRAINS[n]:.1e}")
    assert rel.max() <= 1e-12
    # after the onset of facet softening (well before the RVE peak) the responses part: the RVE peak
    # depends on ℓt through the distributed pre-peak facet damage
    k = int(np.argmax(sig[:, 0]))
    drop = 1.0 - sig[:, 1].max() / sig[k, 0]
    print(f"peak σ11: ℓt {sig[k, 0]:.4f} MPa at E11 = {STRAINS[k]:.1e}, ℓt/2 {sig[:, 1].max():.4f} MPa "
          f"(−{100 * drop:.1f} %)")
    assert n < k and 0.0 < drop < 0.10


def test_dissipation_scales_with_length_factor(tension):
    _, sig, diss, _ = tension
    k = int(np.argmax(sig[:, 0]))
    ratio = diss[-1, 1] / diss[-1, 0]
    print(f"\nend E11 = {STRAINS[-1]:.1e}: σ11/peak {sig[-1, 0] / sig[k, 0]:.3f} (ℓt), {sig[-1, 1] / sig[k, 0]:.3f} (ℓt/2); "
          f"dissipation density {diss[-1, 0]:.4e} / {diss[-1, 1]:.4e} MPa, ratio {ratio:.4f} (target 0.5)")
    # both RVEs are nearly exhausted (residual stress < 5 % of the peak) ...
    assert sig[-1, 0] < 0.05 * sig[k, 0] and sig[-1, 1] < 0.05 * sig[k, 0]
    # ... and dissipate in the ratio of ℓt to 10 %: not exactly, since part of the dissipation is
    # not ℓt-governed (the elastic-limit term ℓσ0²/2E0 of each facet, mixed-mode facets with
    # H0 = Ht (2ω/π)^nt, shear-plastic and frictional sliding) and the tails are cut at the same strain
    assert abs(ratio - 0.5) < 0.05


def test_refuses_cells_beyond_the_large_edge_guard(spec):
    lib = RVELibrary(spec)
    ell = float(lib.realization(spec.seed).ops.length.max())
    h_max = max_cell_size(MAT.tensile_characteristic_length, L, ell)
    assert h_max == pytest.approx(TENSILE_LENGTH_GUARD * MAT.tensile_characteristic_length * L / ell)
    ok = L / (0.999 * h_max)
    RVEMaterial(lib, 2, np.array([3, 4]), length_scale=[1.0, ok])          # just inside: accepted
    with pytest.raises(InputError, match=r"RVE of cell 4 \(h = .* mm\) would get ℓt = .* refine the macro "
                                         r"mesh to h < h_max = .* mm"):
        RVEMaterial(lib, 2, np.array([3, 4]), length_scale=[1.0, L / (1.001 * h_max)])


def test_config_builds_factors_from_cell_volumes():
    from hcg_fe2.fe2.mesh import build_macro_mesh
    from hcg_fe2.fe2.run import build_material_factory, resolve_config
    from hcg_fe2.geometry.shapes import Prism

    base = {"mesh": {"shape": "prism", "size": [50.0, 50.0, 50.0], "element_size": 50.0},
            "material": {"model": "rve", "adaptive": False, "regularization": "crack_band",
                         "rve": {"mix": "benchmark", "box_length": L, "seed": 1, "material": "A",
                                 "solver": {"backend": "superlu"}}},
            "bc": [{"surface": "bottom", "uz": 0.0}, {"surface": "top", "uz": {"value": 0.0, "load": 0.01}}]}
    cfg = resolve_config(config=base)
    mm = build_macro_mesh(Prism(50.0, 50.0, 50.0), 50.0, MPI.COMM_SELF)
    gi = mm.global_cell_index()
    m = build_material_factory(cfg, mm)(gi.size, gi)
    h = L / m.length_scale
    assert np.sum(h ** 3) / (6.0 * np.sqrt(2.0)) == pytest.approx(50.0 ** 3, rel=1e-10)   # Σ V_cell
    with pytest.raises(InputError, match="material.regularization = 'crack_band' needs material.model = 'rve'"):
        resolve_config(config={**base, "material": {"model": "isotropic_elastic", "E": 3e4, "nu": 0.2,
                                                    "regularization": "crack_band"}})
    with pytest.raises(InputError, match="material.regularization = 'band' is unknown"):
        resolve_config(config={**base, "material": {**base["material"], "regularization": "band"}})
