# SPDX-License-Identifier: MIT
"""Partial-surface boundary conditions of FE² (``[[bc]] region``, docs/fe2.md "Partial surfaces").

An elastic beam in three-point bending is loaded by a strip of the top face (a region of
``top``) and pinned at mid-depth of one end face (a region of ``xmin``); its stiffness is
compared with Timoshenko beam theory. Then the refusals of bad regions.
"""
from __future__ import annotations

import copy

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.errors import InputError

COMM = MPI.COMM_SELF
L, B, H = 500.0, 50.0, 100.0      # span (end face to end face), width (y), depth (z), mm
E, NU = 30000.0, 0.2
W = 25.0                            # width of the loading strip, mm


def beam_config(h: float) -> dict:
    """Simply supported beam: u_z = 0 on both end faces (a section may rotate freely: a rotation
    about y moves the end-face points along x only), u_x = u_y = 0 on a band of ``xmin`` at
    mid-depth (a pin on the neutral axis: no axial restraint, no end moment), and the top strip
    x ∈ [L/2 − W/2, L/2 + W/2] pushed down by λ · 1 mm (rigid, frictionless strip)."""
    return {"mesh": {"shape": "prism", "size": [L, B, H], "element_size": h},
            "material": {"model": "isotropic_elastic", "E": E, "nu": NU},
            "bc": [{"surface": "xmin", "uz": 0.0},
                   {"surface": "xmax", "uz": 0.0},
                   {"surface": "xmin", "name": "pin", "region": {"z": [H / 2 - h / 2, H / 2 + h / 2]},
                    "ux": 0.0, "uy": 0.0},
                   {"surface": "top", "name": "load", "region": {"x": [L / 2 - W / 2, L / 2 + W / 2]},
                    "uz": {"load": -1.0}}],
            "load": {"steps": 1},
            "output": {"fields_every": 0, "xdmf": False,
                       "monitor": [{"surface": "bottom", "name": "midspan", "region": {"x": [L / 2 - h, L / 2 + h]}}]}}


def timoshenko_compliance() -> float:
    """Mid-span deflection per unit central load, mm/N: L³/(48 E I) + L/(4 κ G A), κ = 10(1+ν)/(12+11ν)."""
    inertia, area = B * H ** 3 / 12.0, B * H
    shear_modulus = E / (2.0 * (1.0 + NU))
    kappa = 10.0 * (1.0 + NU) / (12.0 + 11.0 * NU)
    return L ** 3 / (48.0 * E * inertia) + L / (4.0 * kappa * shear_modulus * area)


def fe_stiffness(h: float, tmp_path) -> tuple[float, dict]:
    from hcg_fe2.fe2.run import read_history, resolve_config, run

    out = tmp_path / f"beam_h{h:g}"
    s = run(resolve_config(config=beam_config(h)), out, COMM)
    assert s.completed
    hist = read_history(out / "history.csv")
    return -hist["load.Fz_N"][-1] / -hist["load.uz_mm"][-1], hist


def test_strip_loaded_beam_matches_timoshenko(tmp_path):
    """Stiffness P/δ of the loading strip vs Timoshenko beam theory (L/H = 5, shear ≈ 10 % of δ).

    P1 tetrahedra are too stiff in bending (the displacement FE solution is an upper bound of
    the stiffness under prescribed displacement), with an O(h²) error: measured K_FE/K_T = 1.191
    at h = 12.5 mm (8 elements over the depth) and 1.089 at h = 8 mm. The Richardson extrapolation
    K(8) − (K(12.5) − K(8))/((12.5/8)² − 1) gives 1.019 K_T: the remaining 2 % are what beam
    theory leaves out (the strip's local bearing and the rigid-strip constraint). Tolerances:
    the extrapolated stiffness within 4 % of K_T, the h = 8 mesh within 12 % and above K_T, the
    error decreasing with h. Also: the strip's load is carried by the two end faces (1e-8)."""
    k_theory = 1.0 / timoshenko_compliance()
    k12, _ = fe_stiffness(12.5, tmp_path)
    k8, hist = fe_stiffness(8.0, tmp_path)
    r12, r8 = k12 / k_theory, k8 / k_theory
    extrapolated = r8 - (r12 - r8) / ((12.5 / 8.0) ** 2 - 1.0)
    reaction = hist["xmin.Fz_N"][-1] + hist["xmax.Fz_N"][-1]
    print(f"K_FE/K_Timoshenko: h = 12.5 mm {r12:.4f}, h = 8 mm {r8:.4f}, extrapolated {extrapolated:.4f}; "
          f"support/load balance {reaction / -hist['load.Fz_N'][-1]:.10f}; "
          f"bottom mid-span / strip deflection {hist['midspan.uz_mm'][-1] / hist['load.uz_mm'][-1]:.4f}")
    assert 1.0 < r8 < r12
    assert r8 < 1.12
    assert abs(extrapolated - 1.0) < 0.04
    assert abs(reaction / -hist["load.Fz_N"][-1] - 1.0) < 1e-8
    # the pin carries no axial or lateral force (no horizontal load), and the bottom mid-span
    # deflects less than the strip only by the bearing compression under it (a few per cent)
    assert abs(hist["pin.Fx_N"][-1]) < 1e-6 * -hist["load.Fz_N"][-1]
    assert 0.9 < hist["midspan.uz_mm"][-1] / hist["load.uz_mm"][-1] < 1.0


@pytest.mark.parametrize("region, words", [
    ({"w": [0.0, 10.0]}, "bc.3.region: unknown axis 'w'; allowed: x, y, z"),
    ({"x": [260.0, 240.0]}, r"bc.3.region.x = \[260, 240\]: min must be < max"),
    ({"x": [250.0, 250.0]}, r"bc.3.region.x = \[250, 250\]: min must be < max"),
    ({"x": [0.0]}, r"bc.3.region.x = \[0.0\] must be \[min, max\]"),
    ({}, "bc.3.region = {} must be a table of axis ranges"),
    ({"x": [600.0, 700.0]}, r"bc.3.region.x = \[600, 700\] mm lies outside the specimen"),
])
def test_bad_regions_refused_at_config_time(region, words):
    from hcg_fe2.fe2.run import resolve_config

    cfg = beam_config(25.0)
    cfg["bc"][3]["region"] = region
    with pytest.raises(InputError, match=words):
        resolve_config(config=cfg)


def test_bad_region_names_refused():
    from hcg_fe2.fe2.run import resolve_config

    cfg = beam_config(25.0)
    cfg["bc"][3]["name"] = "top"
    with pytest.raises(InputError, match="bc.3.name = 'top' is a surface name"):
        resolve_config(config=copy.deepcopy(cfg))
    cfg = beam_config(25.0)
    cfg["bc"][3]["name"] = "pin"   # the name of another part
    with pytest.raises(InputError, match="bc.3.name = 'pin' is used by bc.2.region"):
        resolve_config(config=cfg)
    cfg = beam_config(25.0)
    del cfg["bc"][3]["region"]
    with pytest.raises(InputError, match=r"bc.3.name needs a bc.3.region"):
        resolve_config(config=cfg)


def test_empty_region_refused_when_meshing(tmp_path):
    """A strip narrower than the elements holds no facet midpoint: refused once the mesh exists
    (collective count, so every rank raises the same line)."""
    from hcg_fe2.fe2.run import resolve_config, run

    cfg = beam_config(25.0)
    cfg["bc"][3]["region"] = {"x": [250.0, 250.5], "y": [0.0, 0.5]}
    cfg = resolve_config(config=cfg)
    with pytest.raises(InputError, match=r"bc.3.region: no facet of surface 'top' has its midpoint in x in "
                                         r"\[250, 250.5\], y in \[0, 0.5\]"):
        run(cfg, tmp_path / "empty", COMM)
