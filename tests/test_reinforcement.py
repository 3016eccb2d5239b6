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

from hcg_fe2.discrete.run import DiscreteRun, read_history, resolve_config, run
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
               ramp_time: float, damping: float, hold: bool = True) -> dict:
    """Tension of the prism: bottom face held, top face pulled along z to ``strain``·L, by a
    smooth ramp then held (``hold``) or at constant velocity after a short ramp."""
    if hold:
        uz = {"type": "smooth_ramp", "value": strain * L, "ramp_time": ramp_time}
    else:
        uz = {"type": "velocity_ramp", "velocity": strain * L / (duration - 0.5 * ramp_time), "ramp_time": ramp_time}
    cfg = {
        "specimen": {"file": specimen_file},
        "material": dict(material),
        "solver": {"duration": duration, "mass_scaling": 25.0, "damping": damping},
        "sets": {"bottom": {"plane": "z", "value": "min"}, "top": {"plane": "z", "value": "max"}},
        "bc": [{"set": "bottom", "ux": 0.0, "uy": 0.0, "uz": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0},
               {"set": "top", "ux": 0.0, "uy": 0.0, "rx": 0.0, "ry": 0.0, "rz": 0.0,
                "uz": uz}],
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
def _run_to_end(cfg, outdir):
    """Run a configuration on one rank and return the DiscreteRun (to inspect the bars)."""
    r = DiscreteRun(cfg, MPI.COMM_SELF, outdir)
    while r.solver.step_count < r.n_steps:
        r.solver.step()
        if r.solver.step_count % r.every == 0:
            r.record()
    r.record()
    return r


def test_rule_of_mixtures_and_bar_strain(specimen_file, tmp_path):
    """Elastic prism, E_c from the same prism without the bar: the axial rigidity with the bar
    is E_c·A + E_s·A_s within 1 % (the embedded bar does not remove the concrete it occupies)
    and the rule of mixtures E_c·A_c + E_s·A_s within 2 %; the bar strain in the middle third
    equals the imposed strain within 3 %."""
    strain = 1.0e-4
    kw = dict(material=ELASTIC, strain=strain, duration=3.0e-3, ramp_time=1.5e-3, damping=3000.0)
    plain = _run_to_end(tie_config(specimen_file, bar=False, **kw), Path(tmp_path) / "plain")
    rc = _run_to_end(tie_config(specimen_file, bar=True, **kw), Path(tmp_path) / "rc")
    delta = strain * L
    force_plain = plain.solver.set_reactions("top")[2]  # support on the specimen: +z in tension
    force_rc = rc.solver.set_reactions("top")[2]
    e = plain.solver.energies()
    assert e.kinetic < 1e-6 * e.internal_work  # static at the end of the hold
    e_c = force_plain / delta * L / (W * W)
    e_s = 2.0e5
    ea_rc = force_rc / delta * L
    ea_embedded = e_c * W * W + e_s * A_S
    ea_mix = e_c * (W * W - A_S) + e_s * A_S
    assert 2.0e4 < e_c < 6.0e4
    assert abs(ea_rc / ea_embedded - 1.0) < 0.01, (ea_rc, ea_embedded, ea_mix)
    assert abs(ea_rc / ea_mix - 1.0) < 0.02, (ea_rc, ea_embedded, ea_mix)
    bars = rc.bars
    mid = np.abs(bars.mesh.nodes[bars.mesh.elements].mean(axis=1)[:, 2] - 0.5 * L) < L / 6.0
    bar_strain = bars.state.axial_force[mid] / (e_s * A_S)
    assert abs(bar_strain.mean() / strain - 1.0) < 0.03, bar_strain / strain


def test_rc_tie_cracks_then_yields(specimen_file, tmp_path):
    """Set-A concrete with the bar pulled at constant rate to 4·ε_y (mean strain).

    The concrete cracks; before yield the tie carries more than the bare bar (tension
    stiffening); once the bar yields at the crack the load sits on the bar's plateau — the force
    equals the bar's axial force at the crack (the cracked concrete carries nothing there), at
    least f_y·A_s and rising only with the steel's hardening. Energy balance with the steel's
    plastic work < 1e-3 throughout.
    """
    comm = MPI.COMM_SELF
    eps_y = FY / 2.0e5
    cfg = tie_config(specimen_file, bar=True, material={"preset": "A"}, strain=4.0 * eps_y, duration=6.0e-3,
                     ramp_time=5.0e-4, damping=1000.0, hold=False)
    out = Path(tmp_path) / "tie"
    run(cfg, out, comm)
    h = read_history(out / "history.csv")
    force = h["top.Fz_N"]
    eps = h["top.uz_mm"] / L
    bar_force = h["tie.max_axial_stress_MPa"] * A_S
    bare = A_S * np.minimum(2.0e5 * eps, FY)
    cracked = h["dissipated_energy_Nmm"] - h["steel.plastic_work_Nmm"]
    window = (eps > 0.6 * eps_y) & (eps < 0.9 * eps_y)
    assert cracked[window].min() > 0.0
    assert np.all(force[window] > 1.05 * bare[window])  # tension stiffening
    late = eps > 2.0 * eps_y
    assert np.all(force[late] >= FY * A_S)
    assert np.abs(force[late] / bar_force[late] - 1.0).max() < 0.02
    # hardening only: the plateau stress stays below f_y + H·(largest plastic strain)
    eps_p = h["steel.max_plastic_strain"][late]
    assert np.all(bar_force[late] <= A_S * (FY + 1500.0 * eps_p) * 1.001)
    assert h["steel.plastic_work_Nmm"][-1] > 0.0 and h["steel.yielded_length_mm"][-1] > 0.0
    assert np.abs(h["energy_error"][5:]).max() < 1e-3


@pytest.mark.mpi
def test_reinforced_run_partition_independent_and_restarts(specimen_file, tmp_path):
    """Same history on 2 ranks as on 1 (round-off), and a restart reproduces the run (bitwise on
    one rank; to round-off on two, where the restarted run may be partitioned differently)."""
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
            if comm.size == 1:  # same partition: bitwise
                assert np.array_equal(a[key], c[key]), key
            else:  # DOLFINx may partition the restarted run differently: round-off
                assert np.allclose(a[key], c[key], rtol=0, atol=1e-9 * scale), key
    comm.barrier()
