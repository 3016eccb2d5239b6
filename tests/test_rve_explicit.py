# SPDX-License-Identifier: MIT
"""Quasi-static explicit RVE increments (``SolverOptions.method = "explicit"``,
``hcg_fe2.rve.explicit``): the static elastic limit, the energy balance of the pseudo-dynamics,
convergence of the peak to the implicit (static) one as the loading rate goes down, purity of
``update`` and option checks.

Benchmark mix (d0 = 6, da = 12 mm), parameter set A, L = 50 mm (84 particles). Measured numbers
are printed (``pytest -s``).
"""
from __future__ import annotations

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.geometry.periodic import generate_periodic_rve
from hcg_fe2.ldpm.material import get_material
from hcg_fe2.rve import mixed
from hcg_fe2.rve.operators import RVEOperators
from hcg_fe2.rve.solver import PeriodicRVESolver, SolverOptions

MAT = get_material("A")
UNIAXIAL = np.array([True, False, False, False, False, False])     # ε11 prescribed, other σ = 0


@pytest.fixture(scope="module")
def ops():
    return RVEOperators(generate_periodic_rve(get_mix("benchmark"), 50.0, 1))


def _explicit(ops, rate=1e-5, **kw):
    return PeriodicRVESolver(ops, MAT, SolverOptions(method="explicit", compute_tangent=False,
                                                     explicit_strain_per_period=rate, **kw))


def _uniaxial(solver, eps):
    e = np.zeros(6)
    e[0] = eps
    return solver.update(e, stress_control=(~UNIAXIAL, np.zeros(6)))


def test_elastic_limit_is_the_static_solution(ops):
    """A slow elastic ramp, then two hold increments: σ11, ε22, ε33 equal the static elastic
    uniaxial-stress solution of C_el and the implicit solver's."""
    eps = 5e-6
    s = _explicit(ops, rate=5e-8)
    r = _uniaxial(s, eps)
    assert r.converged, r.status.reason
    s.advance()
    for _ in range(2):                                          # hold: ΔE = 0, one period each
        r = _uniaxial(s, eps)
        assert r.converged
        s.advance()
    comp = np.linalg.inv(s.elastic_tangent)
    sigma11 = eps / comp[0, 0]
    lateral = comp[1:3, 0] / comp[0, 0] * eps
    imp = PeriodicRVESolver(ops, MAT, SolverOptions(tolerance=1e-12))
    ri = _uniaxial(imp, eps)
    assert ri.converged
    err_s = abs(r.stress[0] / sigma11 - 1.0)
    err_e = float(np.max(np.abs(r.strain[1:3] - lateral))) / eps
    err_i = float(np.max(np.abs(r.stress - ri.stress))) / sigma11
    print(f"\nexplicit elastic uniaxial stress: sigma11 {r.stress[0]:.6f} vs C_el {sigma11:.6f} MPa "
          f"(rel. {err_s:.1e}); lateral strains rel. {err_e:.1e}; vs implicit {err_i:.1e}; "
          f"{s.explicit_setup.steps_per_period:.1f} steps per period; kinetic energy {r.status.kinetic_energy:.1e} N mm")
    assert err_s < 1e-7 and err_e < 1e-7 and err_i < 1e-7
    assert float(np.max(np.abs(r.stress[1:]))) <= 1e-7 * max(MAT.tensile_strength, abs(r.stress[0]))


def test_energy_balance_through_the_peak(ops):
    """Σ V σ·dE = Σ facet internal work + kinetic energy + Σ damping work (central differences:
    first-order quadrature in Δt of the work integrals) along a tension path to 40 % post-peak."""
    s = _explicit(ops)
    res = mixed.run_path(s, mixed.uniaxial_tension(1.2e-3, 24), stop_after_peak=0.4)
    assert res.completed and res.stopped_by_rule, res.reason
    ext = sum(r.external_work for r in res.records)
    damp = sum(r.damping_work for r in res.records)
    kin = res.records[-1].kinetic_energy
    internal = s.committed.internal_work
    dissipated = s.committed.dissipated_energy
    err = abs(ext - internal - kin - damp) / ext
    print(f"\nenergy: external {ext:.4f}, internal {internal:.4f} (dissipated {dissipated:.4f}), kinetic {kin:.2e}, "
          f"damping {damp:.4f} N mm; balance error {err:.1e}; damping/external {damp / ext:.3f}")
    assert err < 1e-4
    assert dissipated > 0.3 * internal                          # past the peak: mostly dissipated


def test_peak_converges_to_the_static_one_as_the_rate_drops(ops):
    """The explicit peak of uniaxial tension approaches the implicit (static) peak from above as
    the loading rate drops; at 2.5e-6 per period it is within 1 %."""
    imp = PeriodicRVESolver(ops, MAT)
    ref = mixed.run_path(imp, mixed.uniaxial_tension(4e-4, 40), stop_after_peak=0.9)
    peak_static = float(np.max(ref.column("stress", 0)))
    errors = []
    for rate in (2e-5, 2.5e-6):
        res = mixed.run_path(_explicit(ops, rate), mixed.uniaxial_tension(4e-4, 40), stop_after_peak=0.9)
        errors.append(float(np.max(res.column("stress", 0))) / peak_static - 1.0)
    print(f"\ntension peak: static {peak_static:.4f} MPa; explicit at 2e-5 and 2.5e-6 per period: "
          f"{errors[0]:+.2%}, {errors[1]:+.2%}")
    assert abs(errors[1]) < abs(errors[0])
    assert abs(errors[1]) < 0.01


def test_update_is_pure_and_options_are_checked(ops):
    s = _explicit(ops)
    r1 = _uniaxial(s, 1e-4)
    s.revert()
    r2 = _uniaxial(s, 1e-4)
    assert np.array_equal(r1.stress, r2.stress) and np.array_equal(r1.strain, r2.strain)
    s.advance()
    assert s.committed.velocity is not None
    with pytest.raises(InputError, match="compute_tangent"):
        SolverOptions(method="explicit")
    with pytest.raises(InputError, match="time_step_safety"):
        SolverOptions(method="explicit", compute_tangent=False, time_step_safety=1.5)
    with pytest.raises(InputError, match="explicit_strain_per_period"):
        SolverOptions(method="explicit", compute_tangent=False, explicit_strain_per_period=0.0)


def test_pure_shear_path_is_elastic_shear_then_softens(ops):
    """pure_shear: ε̄12 prescribed, other stresses 0. A small shear (1e-6) gives the elastic
    solution Mandel σ6 = E6/S66 (S = C_el⁻¹); explicit and implicit peaks agree within 2 %."""
    imp = PeriodicRVESolver(ops, MAT)
    first = mixed.run_path(imp, mixed.pure_shear(1e-6, 1)).records[0]
    s6 = np.sqrt(2.0) * 1e-6 / np.linalg.inv(imp.elastic_tangent)[5, 5]
    ref = mixed.run_path(PeriodicRVESolver(ops, MAT), mixed.pure_shear(1e-3, 20), stop_after_peak=0.7)
    exp = mixed.run_path(_explicit(ops), mixed.pure_shear(1e-3, 20), stop_after_peak=0.7)
    peaks = [float(np.max(r.column("stress", 5))) / np.sqrt(2.0) for r in (ref, exp)]
    print(f"\npure shear: first increment sigma12 {first.stress[5] / np.sqrt(2):.5f} vs elastic {s6 / np.sqrt(2):.5f} MPa; "
          f"peak tau implicit {peaks[0]:.3f}, explicit {peaks[1]:.3f} MPa")
    assert ref.completed and exp.completed and ref.stopped_by_rule and exp.stopped_by_rule
    assert abs(first.stress[5] / s6 - 1.0) < 1e-8
    assert float(np.max(np.abs(first.stress[:5]))) < 1e-7 * abs(first.stress[5])
    assert abs(peaks[1] / peaks[0] - 1.0) < 0.02
