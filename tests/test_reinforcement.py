# SPDX-License-Identifier: MIT
"""Steel bars embedded in discrete LDPM specimens (perfect bond): layouts, aggregates clear of
the bars, rule of mixtures, an RC tie cracking and yielding, energy balance, 1 vs 2 ranks and
restart.

The prism is 50 × 50 × 150 mm (benchmark mix, about 270 particles) with a central bar of
diameter 8 mm (A_s/A = 2.0 %) along z; the bar's ends lie on the loaded faces.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.run import read_history, resolve_config, run
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import get_mix
from hcg_fe2.geometry.reinforcement import Bar, bars_from_config, deep_beam_layout, discretize
from hcg_fe2.geometry.shapes import Prism
from hcg_fe2.geometry.specimen import generate_specimen
from hcg_fe2.io.hdf5 import save_specimen
from hcg_fe2.ldpm.embedding import locate_points

L, W, D_BAR, FY = 150.0, 50.0, 8.0, 376.0
A_S = math.pi * D_BAR ** 2 / 4.0
TIE = {"name": "tie", "start": [25.0, 25.0, 0.0], "end": [25.0, 25.0, L], "diameter": D_BAR, "yield_stress": FY}
ELASTIC = {"preset": "A", "tensile_strength": 1.0e4, "compressive_yield_stress": 1.0e5}


@pytest.fixture(scope="module")
def specimen_file(tmp_path_factory):
    comm = MPI.COMM_WORLD
    path = None
    if comm.rank == 0:
        bar = Bar("tie", np.array([TIE["start"], TIE["end"]]), D_BAR, FY)
        spec = generate_specimen(get_mix("benchmark"), Prism(W, W, L), 3, bars=[bar])
        path = str(tmp_path_factory.mktemp("rc") / "prism_bar.h5")
        save_specimen(spec, path)
    return comm.bcast(path, root=0)


def tie_config(specimen_file: str, *, bar: bool, material: dict, strain: float, duration: float,
               ramp_time: float, damping: float) -> dict:
    """Tension of the prism: bottom face held, top face pulled along z by a smooth ramp."""
    cfg = {
        "specimen": {"file": specimen_file},
        "material": dict(material),
        "solver": {"duration": duration, "mass_scaling": 25.0, "damping": damping},
        "sets": {"bottom": {"plane": "z", "value": "min"}, "top": {"plane": "z", "value": "max"}},
        "bc": [{"set": "bottom", "ux": 0.0, "uy": 0.0, "uz": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0},
               {"set": "top", "ux": 0.0, "uy": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0,
                "uz": {"type": "smooth_ramp", "value": strain * L, "ramp_time": ramp_time}}],
        "output": {"every": 20, "progress_every": 0, "fields_every": 0},
    }
    if bar:
        cfg["reinforcement"] = {"bar": [dict(TIE)], "element_length": 6.0}
    return resolve_config(config=cfg)


def _shared_dir(tmp_path):
    return Path(MPI.COMM_WORLD.bcast(str(tmp_path) if MPI.COMM_WORLD.rank == 0 else None, root=0))


# ---------------------------------------------------------------------------------------- layouts
def test_deep_beam_layouts_match_the_tests_steel():
    """Tension steel: count × area and centroid at D − d; span = 2a + load distance."""
    expected = {"B2": (5, 380.0, 400.0, 200.0), "B10": (5, 380.0, 400.0, 600.0), "B13": (10, 804.0, 800.0, 1200.0)}
    for name, (count, area, d, a) in expected.items():
        lay = deep_beam_layout(name)
        tension = [b for b in lay.bars if b.name == "tension"]
        assert len(tension) == count
        assert all(abs(b.area - area) < 1e-9 * area for b in tension)
        centroid = np.mean([b.points[0, 2] for b in tension])
        assert abs((lay.depth - centroid) - d) < 1e-9
        assert abs(lay.shear_span - a) < 1e-9
        assert abs(lay.span - (2 * a + lay.load_distance)) < 1e-9
        for b in lay.bars:  # every bar inside the beam with its cover
            assert b.points.min(axis=0).min() >= 0.0
            assert np.all(b.points.max(axis=0) <= [lay.length, lay.width, lay.depth])
    b11 = [b for b in deep_beam_layout("B11").bars if b.name == "stirrups_shear"]
    assert b11 and abs(b11[0].area - 29.0) < 1e-9 and b11[0].closed


def test_layout_rules_and_discretization():
    table = {"layer": [{"count": 3, "area": 100.0, "yield_stress": 500.0, "z": 30.0, "y_cover": 20.0}],
             "stirrups": [{"spacing": 50.0, "diameter": 6.0, "yield_stress": 400.0, "x_range": [25.0, 175.0]}]}
    bars = bars_from_config(table, (np.zeros(3), np.array([200.0, 100.0, 100.0])))
    layer = [b for b in bars if not b.closed]
    stirrups = [b for b in bars if b.closed]
    assert [b.points[0, 1] for b in layer] == [20.0, 50.0, 80.0]
    assert [b.points[0, 0] for b in stirrups] == [25.0, 75.0, 125.0, 175.0]
    mesh = discretize(bars, 10.0)
    lengths = np.linalg.norm(mesh.nodes[mesh.elements[:, 1]] - mesh.nodes[mesh.elements[:, 0]], axis=1)
    assert lengths.max() <= 10.0 + 1e-9
    total = sum(b.length for b in bars)
    assert abs(lengths.sum() - total) < 1e-9 * total
    # a closed stirrup has as many elements as nodes
    first = mesh.element_bar == len(layer)
    assert np.unique(mesh.elements[first]).size == int(first.sum())
    with pytest.raises(InputError, match="reinforcement.layer\\[0\\].count"):
        bars_from_config({"layer": [{"count": 0, "area": 1.0, "yield_stress": 1.0, "z": 30.0}]},
                         (np.zeros(3), np.ones(3) * 100))
    with pytest.raises(InputError, match="diameter .* or area"):
        bars_from_config({"bar": [{"start": [0, 0, 0], "end": [1, 0, 0], "yield_stress": 1.0}]})


def test_aggregates_do_not_overlap_the_bar(specimen_file):
    from hcg_fe2.io.hdf5 import load_specimen

    spec = load_specimen(specimen_file)
    c = spec.nodes[spec.diameters > 0]
    r = 0.5 * spec.diameters[spec.diameters > 0]
    clearance = np.hypot(c[:, 0] - 25.0, c[:, 1] - 25.0) - r - 0.5 * D_BAR
    assert clearance.min() >= 0.0
    assert 0.99 < spec.placed_particle_volume / spec.target_particle_volume <= 1.0


def test_bar_nodes_located_with_partition_of_unity(specimen_file):
    from hcg_fe2.io.hdf5 import load_specimen

    spec = load_specimen(specimen_file)
    pts = np.array([[25.0, 25.0, z] for z in np.linspace(0.0, L, 26)])
    emb = locate_points(spec.nodes, spec.tets, pts)
    assert np.allclose(emb.weights.sum(axis=1), 1.0, atol=1e-14) and emb.weights.min() >= 0.0
    back = np.einsum("mi,mik->mk", emb.weights, spec.nodes[spec.tets[emb.tet]])
    assert np.abs(back - pts).max() < 1e-6
    with pytest.raises(InputError, match="outside the specimen"):
        locate_points(spec.nodes, spec.tets, np.array([[25.0, 25.0, L + 5.0]]))


# -------------------------------------------------------------------------------- mechanics
def test_rule_of_mixtures_and_bar_strain(specimen_file, tmp_path):
    """Elastic prism: K_RC = E_c·A_c + E_s·A_s (E_c from the same prism without the bar) within
    2 %; bar strain = imposed strain in the middle third within 3 %."""
    comm = MPI.COMM_SELF
    strain = 1.0e-4
    kw = dict(material=ELASTIC, strain=strain, duration=3.0e-3, ramp_time=1.5e-3, damping=3000.0)
    out = Path(tmp_path)
    plain = run(tie_config(specimen_file, bar=False, **kw), out / "plain", comm)
    rc = run(tie_config(specimen_file, bar=True, **kw), out / "rc", comm)
    hp, hr = read_history(out / "plain" / "history.csv"), read_history(out / "rc" / "history.csv")
    delta = strain * L
    k_plain = -hp["top.Fz_N"][-1] / delta  # reaction of the support on the specimen
    k_rc = -hr["top.Fz_N"][-1] / delta
    assert hp["kinetic_energy_Nmm"][-1] < 1e-4 * hp["internal_work_Nmm"][-1]
    e_c = k_plain * L / (W * W)
    e_s = 2.0e5
    k_mix = e_c * (W * W - A_S) + e_s * A_S
    k_embedded = e_c * W * W + e_s * A_S  # the concrete is not removed where the bar is
    assert abs(k_rc / k_mix - 1.0) < 0.02, (k_rc, k_mix, k_embedded)
    assert abs(k_rc / k_embedded - 1.0) < 0.01, (k_rc, k_mix, k_embedded)
    stress = hr["tie.max_axial_stress_MPa"][-1]
    assert abs(stress / (e_s * strain) - 1.0) < 0.03
    assert hr["energy_error"][-1] < 1e-3
    rc.__dict__  # noqa: B018 (keep the summary alive for debugging)


def test_rc_tie_cracks_then_yields(specimen_file, tmp_path):
    """Set-A concrete with a bar pulled to 4·ε_y: cracks, tension stiffening above the bare bar
    before yield, then the load tends to the bar's plateau A_s(f_y + E_t (ε − ε_y)); energy
    balance with plastic work < 1e-3."""
    comm = MPI.COMM_SELF
    eps_y = FY / 2.0e5
    strain = 4.0 * eps_y
    cfg = tie_config(specimen_file, bar=True, material={"preset": "A"}, strain=strain, duration=6.0e-3,
                     ramp_time=6.0e-3, damping=1000.0)
    out = Path(tmp_path) / "tie"
    run(cfg, out, comm)
    h = read_history(out / "history.csv")
    force = -h["top.Fz_N"]
    eps = h["top.uz_mm"] / L
    bare = A_S * np.minimum(2.0e5 * eps, FY)
    concrete_peak = force[eps < 0.5 * eps_y].max()
    assert concrete_peak > 3.0 * A_S * 2.0e5 * eps[np.argmax(np.where(eps < 0.5 * eps_y, force, -1))]
    # after cracking, before yield: above the bare bar (tension stiffening), below the uncracked line
    window = (eps > 0.6 * eps_y) & (eps < 0.9 * eps_y)
    assert np.all(force[window] > bare[window])
    # at the end: the plateau of the bar (hardening E·H/(E+H)), within 5 %
    e_t = 2.0e5 * 1500.0 / (2.0e5 + 1500.0)
    plateau = A_S * (FY + e_t * (eps[-1] - eps_y))
    assert abs(force[-1] / plateau - 1.0) < 0.05, (force[-1], plateau)
    assert h["steel.plastic_work_Nmm"][-1] > 0.0
    assert h["steel.yielded_length_mm"][-1] > 0.5 * L
    assert np.abs(h["energy_error"][len(h["energy_error"]) // 4:]).max() < 1e-3


@pytest.mark.mpi
def test_reinforced_run_partition_independent_and_restarts(specimen_file, tmp_path):
    """Same history on 2 ranks as on 1 (round-off), and a restart reproduces the run."""
    comm = MPI.COMM_WORLD
    out = _shared_dir(tmp_path)
    cfg = tie_config(specimen_file, bar=True, material={"preset": "A"}, strain=2.0e-3, duration=1.2e-3,
                     ramp_time=1.2e-3, damping=1000.0)
    cfg["output"]["checkpoint_every"] = 200
    run(copy.deepcopy(cfg), out / "world", comm)
    run(copy.deepcopy(cfg), out / "split", comm, max_steps=400)
    run(copy.deepcopy(cfg), out / "split", comm, restart=True)
    if comm.rank == 0:
        run(copy.deepcopy(cfg), out / "self", MPI.COMM_SELF)
        a = read_history(out / "world" / "history.csv")
        b = read_history(out / "self" / "history.csv")
        c = read_history(out / "split" / "history.csv")
        assert np.abs(a["top.Fz_N"]).max() > 100.0
        assert a["steel.max_stress_MPa"].max() > 10.0
        for key in ("top.Fz_N", "steel.max_stress_MPa", "internal_work_Nmm", "tie.max_axial_stress_MPa"):
            scale = max(np.abs(b[key]).max(), 1e-300)
            assert np.allclose(a[key], b[key], rtol=0, atol=1e-9 * scale), key
            assert np.array_equal(a[key], c[key]), key
    comm.barrier()
