# SPDX-License-Identifier: MIT
"""The facet dissipation profile of ``benchmarks/bench_fe2_prism_compression.py``
(``--facet-profile``, ``--reprofile``): on a synthetic run with a uniform dissipation density
every layer and zone reports that density, the bins hold all the energy, and values between two
facet frames are interpolated linearly in the strain."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

SIZE = (50.0, 50.0, 100.0)
GRID = 2.5          # mm: cell centres of a regular grid; the bin edges fall on cell faces
DENSITY = 1e-3      # N·mm per mm³ in the first frame (1 mJ/cm³), twice that in the second


def _synthetic_run(folder: Path) -> None:
    """A history (top displaced to ε = 1e-3 at t = 1 and 2e-3 at t = 2, load peaking at t = 1)
    and two facet frames at t = 1, 2 with one tiny facet per grid cell carrying DENSITY × its volume."""
    from hcg_fe2.io.vtk import write_facets_vtu, write_pvd

    folder.mkdir(parents=True)
    lines = ["# synthetic history", "time_s,top.uz_mm,top.Fz_N,bottom.Fz_N",
             "0,0,0,0", "1,-0.1,-1000,1000", "2,-0.2,-500,500"]
    (folder / "history.csv").write_text("\n".join(lines) + "\n")
    axes = [np.arange(GRID / 2, L, GRID) for L in SIZE]
    c = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    tri = np.array([[0.1, 0.0, 0.0], [-0.05, 0.1, 0.0], [-0.05, -0.1, 0.0]])   # mean offset 0
    vertices = c[:, None, :] + tri[None, :, :]
    (folder / "facets").mkdir()
    frames = []
    for k, t in enumerate((1.0, 2.0)):
        energy = np.full(len(c), (k + 1) * DENSITY * GRID ** 3)
        write_facets_vtu(folder / "facets" / f"facets_{k:05d}.vtu", vertices, {"dissipated_energy_Nmm": energy})
        frames.append((t, f"facets/facets_{k:05d}.vtu"))
    write_pvd(folder / "facets.pvd", frames)


def test_uniform_density_in_every_bin_and_linear_in_strain(tmp_path):
    import bench_fe2_prism_compression as bench

    _synthetic_run(tmp_path / "run")
    rows = bench.facet_profile(tmp_path / "run", list(SIZE), strains=(1.0e-3, 1.5e-3, 2.0e-3))
    volume = float(np.prod(SIZE))
    for row, factor in zip(rows, (1.0, 1.5, 2.0, 1.0)):       # the last row: the peak, at ε = 1e-3
        expected = factor * DENSITY * 1e3                    # mJ/cm³
        assert row["strain"] == pytest.approx(factor * 1e-3, rel=1e-12)
        for key in ("lateral", "lateral_mid", "ends"):
            np.testing.assert_allclose(row[key], expected, rtol=1e-12)
        assert row["total"] == pytest.approx(expected, rel=1e-12)
        assert np.sum(row["dissipated_Nmm"]) == pytest.approx(factor * DENSITY * volume, rel=1e-12)
    assert rows[-1]["at"] == "peak" and rows[-1]["stress_MPa"] == pytest.approx(1000.0 / (SIZE[0] * SIZE[1]))
    assert rows[0]["layer_edges_mm"] == [0.0, 10.0, 25.0] and rows[0]["end_edges_mm"] == [0.0, 10.0, 20.0, 50.0]


def test_quasi_static_checks_skip_the_start_of_the_ramp():
    import bench_fe2_prism_compression as bench

    h = {"top.uz_mm": np.array([0.0, -0.005, -0.1, -0.2]), "top.Fz_N": np.array([0.0, -10.0, -1000.0, -500.0]),
         "bottom.Fz_N": np.array([0.0, 5.0, 999.0, 500.0]),
         "kinetic_energy_Nmm": np.array([0.0, 0.5, 0.01, 0.02]), "external_work_Nmm": np.array([0.0, 1.0, 10.0, 40.0])}
    q = bench.quasi_static(h, SIZE)
    assert q["max_kinetic_over_work_beyond_1e-4"] == pytest.approx(1e-3)    # ε = 5e-5 (ratio 0.5) excluded
    assert q["max_kinetic_over_work"] == pytest.approx(0.5)                 # over the run: the first row only excluded
    assert q["reaction_mismatch_at_peak"] == pytest.approx(1e-3)
