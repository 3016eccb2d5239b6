# SPDX-License-Identifier: MIT
"""Rigid-plate penalty contact with Coulomb friction: kernel vs twin, exact stick/slip facts,
and plates on a small elastic LDPM block (pressed = prescribed displacement, μN plateau,
separation, energy balance, restart). Equations: docs/contact.md."""
from __future__ import annotations

import math

import numpy as np
import pytest
from mpi4py import MPI

from hcg_fe2.discrete.boundary import Constant, VelocityRamp
from hcg_fe2.discrete.contact import (DEFAULT_PENALTY_FACTOR, RigidPlate, plane_axes, plates_from_config,
                                      translational_row_sums)
from hcg_fe2.discrete.partition import distribute_specimen
from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.contact import ContactState, contact_forces
from tests.contact_setup import SIZE, Delayed, Knots, block_solver, make_block, run, stable_step_bound
from tests.twin_contact import twin_contact_forces

Z = np.array([0.0, 0.0, 1.0])
X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])


def _as_dict(state: ContactState) -> dict:
    return {k: getattr(state, k).copy() for k in ("tangential_force", "relative_position", "normal_force", "gap",
                                                  "friction_work", "penalty_energy", "force")}


# ------------------------------------------------------------------------------------------------ kernel
def test_kernel_matches_twin_over_a_random_sequence():
    rng = np.random.default_rng(7)
    nc = 60
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    a1, a2 = plane_axes(n)
    half = np.array([3.0, 2.0])
    p0 = np.array([0.3, -0.2, 0.1])
    x0 = rng.uniform(-4.0, 4.0, size=(nc, 3))
    x0 += np.outer((p0 - x0) @ n + rng.uniform(-5e-3, 5e-3, nc), n)   # near the face plane
    k_n = rng.uniform(1e3, 5e3, nc)
    k_t = rng.uniform(0.5, 2.0, nc) * k_n
    state = ContactState.initial(x0 - p0)
    twin = _as_dict(state)
    u = np.zeros((nc, 3))
    n_contact = n_slip = 0
    for step in range(40):
        u += rng.normal(scale=2e-3, size=(nc, 3))
        p = p0 + np.array([1e-3, -5e-4, 0.0]) * step + 1e-3 * np.sin(step) * n
        old_ft = state.tangential_force.copy()
        forces = contact_forces(x0 + u, p, n, a1, a2, half, k_n, k_t, 0.4, state)
        twin = twin_contact_forces(x0 + u, p, n, a1, a2, half, k_n, k_t, 0.4, twin)
        for key, ref in twin.items():
            got = getattr(state, key)
            assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(ref).max())), (step, key)
        assert np.array_equal(forces, state.force)
        on = state.normal_force > 0
        n_contact += int(on.sum())
        n_slip += int(np.sum(np.isclose(np.linalg.norm(state.tangential_force, axis=1), 0.4 * state.normal_force)
                             & on & (np.linalg.norm(old_ft, axis=1) > 0)))
    assert n_contact > 200 and n_slip > 20, (n_contact, n_slip)   # all branches were visited


def _one_node(k=1000.0, kt=None):
    state = ContactState.initial(np.zeros((1, 3)))
    return state, np.array([k]), np.array([k if kt is None else kt])


def test_stick_slip_onset_exactly_at_mu_fn_and_slip_work():
    """f_n = 10 N (g = −0.01 mm, k = 1000 N/mm), μ = 0.5: stick while k_t s ≤ 5 N, i.e. s ≤ 5e-3 mm."""
    state, kn, kt = _one_node()
    half = np.array([10.0, 10.0])
    mu, g = 0.5, -0.01

    def at(s):
        return contact_forces(np.array([[s, 0.0, g]]), np.zeros(3), Z, X, Y, half, kn, kt, mu, state)[0]

    f = at(0.0)
    assert f[2] == pytest.approx(10.0, rel=1e-14) and f[0] == 0.0
    f = at(4.999e-3)                                   # still sticking: elastic spring
    assert f[0] == pytest.approx(-4.999, rel=1e-12) and state.friction_work[0] == 0.0
    f = at(5.001e-3)                                   # 1e-6 mm past the onset: slipping at exactly μ f_n
    assert abs(f[0]) == pytest.approx(5.0, rel=1e-14)
    assert state.friction_work[0] == pytest.approx(5.0 * 1e-6, rel=1e-6)
    # continued sliding by S in 100 increments: work = μ f_n × slip, force stays μ f_n
    w0 = state.friction_work[0]
    for s in np.linspace(5.001e-3, 2.5001e-2, 101)[1:]:
        f = at(s)
        assert abs(f[0]) == pytest.approx(5.0, rel=1e-14)
    assert state.friction_work[0] - w0 == pytest.approx(5.0 * 2.0e-2, rel=1e-12)
    # reversal: the spring unloads elastically (stick) before slipping the other way
    f = at(2.5001e-2 - 4e-3)
    assert f[0] == pytest.approx(-5.0 + 4.0, rel=1e-10)
    assert state.penalty_energy[0] == pytest.approx(0.5 * 10.0 ** 2 / 1000 + 0.5 * 1.0 / 1000, rel=1e-10)


def test_separation_and_leaving_the_footprint_reset_the_contact():
    state, kn, kt = _one_node()
    half = np.array([1.0, 1.0])
    mu = 0.5

    def at(x, y, g):
        return contact_forces(np.array([[x, y, g]]), np.zeros(3), Z, X, Y, half, kn, kt, mu, state)[0]

    at(0.0, 0.0, -0.01)
    at(3e-3, 0.0, -0.01)
    assert state.tangential_force[0, 0] == pytest.approx(-3.0)
    f = at(3e-3, 0.0, 1e-9)                              # lifted: nothing remains
    assert np.all(f == 0.0) and np.all(state.tangential_force == 0.0) and state.penalty_energy[0] == 0.0
    f = at(4e-3, 0.0, -0.01)                             # back in contact: spring restarts from 0
    assert f[0] == pytest.approx(-1.0, rel=1e-10)
    f = at(1.0 + 1e-9, 0.0, -0.01)                       # outside the footprint: no force
    assert np.all(f == 0.0) and np.all(state.tangential_force == 0.0)
    assert state.gap[0] == pytest.approx(-0.01)


def test_kernel_refuses_bad_frames():
    state, kn, kt = _one_node()
    with pytest.raises(InputError, match="orthonormal"):
        contact_forces(np.zeros((1, 3)), np.zeros(3), Z, X, X, [1, 1], kn, kt, 0.5, state)
    with pytest.raises(InputError, match="friction"):
        contact_forces(np.zeros((1, 3)), np.zeros(3), Z, X, Y, [1, 1], kn, kt, -0.1, state)


# ------------------------------------------------------------------------------------------------ config
def test_plates_from_config():
    (p,) = plates_from_config([{"name": "load", "centre": [24, 24, 48], "normal": "-z", "size": [40, 20],
                                "uz": {"type": "velocity_ramp", "velocity": -0.5, "ramp_time": 1e-3}}])
    assert p.normal == (0.0, 0.0, -1.0) and p.half_size == (20.0, 10.0)
    assert p.friction == 0.5 and p.penalty_factor == DEFAULT_PENALTY_FACTOR
    a1, a2 = p.axes
    assert np.allclose(a1, X) and np.allclose(np.abs(a2), Y)
    assert p.displacement(2e-3)[2] == pytest.approx(-0.5 * 1.5e-3) and p.displacement(2e-3)[0] == 0.0
    (s,) = plates_from_config([{"name": "s", "centre": [0, 0, 0], "normal": [1, 1, 0], "size": [5, 5]}])
    assert np.allclose(s.normal, np.array([1, 1, 0]) / math.sqrt(2)) and s.motion == {}


@pytest.mark.parametrize("change, word", [
    ({"frictoin": 0.3}, "frictoin"),
    ({"friction": -0.1}, "friction"),
    ({"penalty_factor": 0.0}, "penalty_factor"),
    ({"capture_distance": -1}, "capture_distance"),
    ({"size": [10]}, "size"),
    ({"size": [10, -2]}, "size"),
    ({"normal": "z+"}, "normal"),
    ({"normal": [0, 0, 0]}, "normal"),
    ({"centre": [1, 2]}, "centre"),
    ({"rx": 0.0}, "rx"),
    ({"uz": {"type": "jump"}}, "jump"),
    ({"name": "a.b"}, "name"),
])
def test_bad_plate_tables_are_refused(change, word):
    table = {"name": "load", "centre": [0, 0, 0], "normal": "+z", "size": [10, 10]}
    table.update(change)
    with pytest.raises(InputError, match=word):
        plates_from_config([table])


def test_duplicate_and_missing_plate_keys():
    t = {"name": "a", "centre": [0, 0, 0], "normal": "+z", "size": [1, 1]}
    with pytest.raises(InputError, match="twice"):
        plates_from_config([t, dict(t)])
    with pytest.raises(InputError, match="size"):
        plates_from_config([{k: v for k, v in t.items() if k != "size"}])


# ------------------------------------------------------------------------------------------------ block
@pytest.fixture(scope="module")
def part():
    return distribute_specimen(make_block(), MPI.COMM_SELF)


def _plate(motion, friction=0.5, **kw):
    return RigidPlate("load", centre=(SIZE / 2, SIZE / 2, SIZE), normal=(0.0, 0.0, -1.0), half_size=(30.0, 30.0),
                      motion=motion, friction=friction, **kw)


def test_pressed_plate_gives_the_prescribed_displacement_reaction(part):
    """Frictionless plate driven down vs u_z prescribed on the same top nodes, same Δt."""
    ramp = VelocityRamp(-10.0, 1.0e-4)
    solver, plate = block_solver(part, plate=_plate({2: ramp}, friction=0.0))
    n_steps = int(3.0e-4 / solver.dt)
    h = run(solver, plate, n_steps)
    direct, _ = block_solver(part, top={2: ramp}, time_step=solver.dt)
    d = run(direct, None, n_steps)
    free, _ = block_solver(part, top={2: ramp})
    top_nodes = int(np.count_nonzero(solver.node_sets["top"].mask))
    assert plate.n_global == top_nodes == h["load.contact_nodes"][-1] == 30
    fp, fd = h["load.Fz_N"], d["top_Fz"]
    assert fd[-1] < -4000.0                                      # the block is loaded (≈ 4.4 kN)
    err_end = abs(fp[-1] / fd[-1] - 1.0)
    err_max = np.abs(fp - fd).max() / np.abs(fd).max()
    delta = abs(h["load.uz_mm"][-1])
    pen = h["load.max_penetration_mm"][-1]
    dt_ratio = solver.dt / free.dt
    print(f"\npenalty_factor {plate.plate.penalty_factor}: reaction error end {err_end:.2e}, max {err_max:.2e}; "
          f"max penetration {pen:.3e} mm = {pen / delta:.2%} of the plate travel {delta:.3e} mm; "
          f"Δt with/without plate {dt_ratio:.3f} (bound {1 / math.sqrt(1 + plate.plate.penalty_factor):.3f})")
    assert err_end < 1e-2 and err_max < 1e-2
    # penetration = f_n / k_n node by node, and below 2 % of the plate travel (tolerance for β = 1)
    on = plate.state.normal_force > 0
    assert np.allclose(-plate.state.gap[on], plate.state.normal_force[on] / plate.k_n[on], rtol=1e-12)
    assert pen <= 0.02 * delta
    # the step shrinks by no more than 1/√(1 + β) (k_t = k_n)
    assert solver.dt >= stable_step_bound(free.dt, plate.plate.penalty_factor) * (1 - 1e-12)
    assert dt_ratio < 1.0


def test_penalty_is_the_node_row_sum_times_the_factor(part):
    solver, plate = block_solver(part, plate=_plate({}, penalty_factor=2.5, tangential_penalty_ratio=0.5))
    rows = translational_row_sums(solver)
    assert np.allclose(plate.k_n, 2.5 * rows[plate.nodes], rtol=1e-14)
    assert np.allclose(plate.k_t, 0.5 * plate.k_n, rtol=1e-14)
    extra = plate.stiffness_rows()
    assert np.allclose(extra[plate.nodes, 2], plate.k_n) and np.allclose(extra[plate.nodes, 0], plate.k_t)
    assert np.all(extra[:, 3:] == 0.0) and np.count_nonzero(extra.any(axis=1)) == plate.nodes.size


def test_misplaced_plates_are_refused(part):
    with pytest.raises(InputError, match="captures no surface node"):
        block_solver(part, plate=RigidPlate("far", (24, 24, 60), (0, 0, -1), (10, 10)))
    with pytest.raises(InputError, match="overlaps"):
        block_solver(part, plate=RigidPlate("deep", (24, 24, 47.5), (0, 0, -1), (10, 10)))


T_PRESS, T_SLIDE, T_LIFT, T_END = 1.5e-4, 5.0e-4, 5.8e-4, 6.2e-4


def _press_slide_lift(mu=0.5, lift=True):
    uz = Knots((0.0, T_PRESS, T_SLIDE, T_LIFT), (0.0, -2.5e-3, -2.5e-3, 5.0e-3 if lift else -2.5e-3))
    ux = Delayed(VelocityRamp(50.0, 1.0e-4), T_PRESS)
    return _plate({0: ux, 2: uz}, friction=mu)


@pytest.fixture(scope="module")
def sliding_run(part):
    solver, plate = block_solver(part, plate=_press_slide_lift())
    return solver, plate, run(solver, plate, int(T_END / solver.dt))


def test_sliding_plateaus_at_mu_n_and_friction_work_is_mu_n_slip(sliding_run):
    solver, plate, h = sliding_run
    t = h["t"]
    n_force = -h["load.Fz_N"]
    assert n_force[(t > T_PRESS) & (t < T_SLIDE)].min() > 4000.0
    early = (t > T_PRESS) & (t < T_PRESS + 5e-5)
    assert np.all(h["load.Fx_N"][early] < 0.25 * n_force[early])    # sticking first
    window = (t > T_PRESS + 2.0e-4) & (t < T_SLIDE)                 # after full slip is reached
    ratio = h["load.Fx_N"][window] / (0.5 * n_force[window])
    print(f"\nF_t/(μN) over the plateau: {ratio.min():.5f} .. {ratio.max():.5f}")
    assert np.all(np.abs(ratio - 1.0) < 1e-2)
    assert np.all(np.linalg.norm(np.stack([h["load.Fx_N"], h["load.Fy_N"]]), axis=0)
                  <= 0.5 * np.abs(h["load.Fz_N"]) * (1 + 1e-12))   # never outside the Coulomb cone
    # friction work over the window = ∫ μ N du_plate (the block stands still while the plate slides)
    i, j = np.nonzero(window)[0][[0, -1]]
    dw = h["friction_work"][j] - h["friction_work"][i]
    du = np.diff(h["load.ux_mm"][i:j + 1])
    expected = float(np.sum(0.5 * 0.5 * (n_force[i:j] + n_force[i + 1:j + 1]) * du))
    print(f"friction work {dw:.4f} N·mm vs μ∫N du {expected:.4f} N·mm ({dw / expected - 1:+.2e})")
    assert dw == pytest.approx(expected, rel=1e-2)
    assert h["dissipated"][-1] == pytest.approx(h["friction_work"][-1], rel=1e-12)


def test_lifted_plate_leaves_no_force(sliding_run):
    solver, plate, h = sliding_run
    after = h["load.uz_mm"] > 1.0e-3            # the plate is 1 µm above the unloaded top face
    assert after.sum() > 50
    for key in ("load.Fx_N", "load.Fy_N", "load.Fz_N", "load.contact_nodes", "load.max_penetration_mm"):
        assert np.all(h[key][after] == 0.0), key
    s = plate.state
    assert np.all(s.tangential_force == 0.0) and np.all(s.normal_force == 0.0) and np.all(s.force == 0.0)
    assert np.all(s.penalty_energy == 0.0) and np.all(s.gap > 0.0)


def test_energy_balance_with_contact_and_friction(part):
    """Undamped press and slide: W_ext(plate) = W_int(facets + penalty + friction) + K."""
    motion = {2: Knots((0.0, 1.0e-4), (0.0, -2.5e-3)), 0: Delayed(VelocityRamp(100.0, 5.0e-5), 1.0e-4)}
    solver, plate = block_solver(part, plate=_plate(motion), damping=0.0)
    h = run(solver, plate, int(2.5e-4 / solver.dt))
    assert h["W_damp"][-1] == 0.0 and h["friction_work"][-1] > 0.1 * h["W_ext"][-1]
    loaded = h["W_ext"] > 1e-2 * h["W_ext"][-1]
    print(f"\nenergy error (undamped, friction {h['friction_work'][-1]:.2f} of W_ext {h['W_ext'][-1]:.2f} N·mm): "
          f"max {h['energy_error'][loaded].max():.2e}")
    assert h["energy_error"][loaded].max() < 1e-3


def test_checkpoint_restore_continues_bitwise(part):
    """Restore the plate (and the solver arrays) into a fresh solver: the continuation is identical."""
    motion = {2: Knots((0.0, 5.0e-5), (0.0, -2.0e-3)), 0: Delayed(VelocityRamp(100.0, 2.0e-5), 5.0e-5)}
    a, pa = block_solver(part, plate=_plate(motion))
    b, pb = block_solver(part, plate=_plate(motion))
    n1, n2 = 200, 100
    run(a, pa, n1)
    ha = run(a, pa, n2)
    run(b, pb, n1)
    saved = pb.checkpoint()
    c, pc = block_solver(part, plate=_plate(motion))
    for name in ("u", "theta"):
        getattr(c, name)[:] = getattr(b, name)
    for name in ("velocity", "f_int", "_previous_external", "_previous_q", "_snapshot"):
        setattr(c, name, getattr(b, name))
    for name in ("time", "step_count", "_local_external", "_local_damping"):
        setattr(c, name, getattr(b, name))
    c.state = b.state.copy()
    pc.restore(saved)
    assert pc.history() == pb.history()
    again = pc.checkpoint()
    assert saved.keys() == again.keys() and all(np.array_equal(saved[k], again[k]) for k in saved)
    hc = run(c, pc, n2)
    assert hc.keys() == ha.keys()
    for key in ha:
        assert np.array_equal(ha[key], hc[key]), key
    assert np.abs(ha["load.Fx_N"]).max() > 100.0 and ha["friction_work"][-1] > 0.0
