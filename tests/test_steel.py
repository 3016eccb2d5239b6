# SPDX-License-Identifier: MIT
"""Tests of hcg_fe2.ldpm.steel: fibre section, bar-alone elasto-plastic response, cantilever vs
beam theory, stiffness = Jacobian, rigid-body motions, mass sums, plastic moment, in-place
update, kernel = NumPy twin, explicit time step bounds."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hcg_fe2.errors import InputError
from hcg_fe2.ldpm import steel as st
from hcg_fe2.ldpm.steel import BarElements, FibreSection, SteelMaterial, SteelState
from tests.twin_steel import twin_bar_forces

STEEL = SteelMaterial()
D = 10.0
SEC = FibreSection.circular(diameter=D)
SKEW = np.array([1.0, 2.0, 2.0]) / 3.0


def straight_bar(n_el, total_length, direction=SKEW, section=SEC, material=STEEL,
                 reference_vector=None):
    x = np.outer(np.linspace(0.0, total_length, n_el + 1), direction)
    conn = np.stack([np.arange(n_el), np.arange(1, n_el + 1)], axis=1)
    return BarElements.from_nodes(x, conn, section, material,
                                  reference_vector=reference_vector), x


def forces(el, u, theta, old, new=None):
    out = np.zeros((el.n_nodes, 6))
    st.bar_forces(np.ascontiguousarray(u), np.ascontiguousarray(theta), el, old,
                  old if new is None else new, out)
    return out


def assemble(el):
    ke = st.element_stiffness(el)
    n = 6 * el.n_nodes
    k = np.zeros((n, n))
    for e in range(el.n_elements):
        dofs = np.r_[6 * el.node_i[e]:6 * el.node_i[e] + 6, 6 * el.node_j[e]:6 * el.node_j[e] + 6]
        k[np.ix_(dofs, dofs)] += ke[e]
    return k


# ----------------------------------------------------------------------------------------------
# material and section
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("field,value", [("youngs_modulus", 0.0), ("youngs_modulus", math.nan),
                                         ("poisson_ratio", 0.5), ("yield_stress", -1.0),
                                         ("hardening_modulus", -1.0), ("density", math.inf)])
def test_material_validation_names_the_field(field, value):
    with pytest.raises(InputError, match=field):
        SteelMaterial(**{field: value})


@pytest.mark.parametrize("n_rings,n_per_ring", [(1, 3), (2, 8), (3, 12), (4, 5)])
def test_circular_section_area_and_inertia_exact(n_rings, n_per_ring):
    d = 16.0
    s = FibreSection.circular(diameter=d, n_rings=n_rings, n_per_ring=n_per_ring)
    a, i = math.pi * d * d / 4.0, math.pi * d ** 4 / 64.0
    y, z, fa = s.fibre_y, s.fibre_z, s.fibre_area
    assert abs(fa.sum() / a - 1.0) < 1e-14
    assert abs(np.sum(fa * y * y) / i - 1.0) < 1e-14
    assert abs(np.sum(fa * z * z) / i - 1.0) < 1e-14
    for m in (fa * y, fa * z, fa * y * z):
        assert abs(m.sum()) < 1e-13 * i / d
    assert s.torsion_constant == 2.0 * i and abs(s.shear_area / (0.9 * a) - 1.0) < 1e-15
    s2 = FibreSection.circular(area=a, n_rings=n_rings, n_per_ring=n_per_ring)
    assert np.allclose(s2.fibre_y, y, rtol=1e-14, atol=1e-14)
    with pytest.raises(InputError, match="diameter"):
        FibreSection.circular(diameter=d, area=a)
    with pytest.raises(InputError, match="n_per_ring"):
        FibreSection.circular(diameter=d, n_per_ring=2)


# ----------------------------------------------------------------------------------------------
# bar alone: uniaxial elasto-plastic response
# ----------------------------------------------------------------------------------------------

def uniaxial_expected(m, path):
    """Piecewise-linear closed form of the path 0 → ε1 > ε_y → ε2 < compressive yield → ε3
    (ε3 beyond the tensile yield after reloading): stress, accumulated α at each point."""
    e, h, fy = m.youngs_modulus, m.hardening_modulus, m.yield_stress
    et = e * h / (e + h)
    ey = fy / e
    e1, e2, e3 = path["e1"], path["e2"], path["e3"]
    a1 = (e * e1 - fy) / (e + h)                  # α after loading to ε1
    sy1 = fy + h * a1
    ec = e1 - 2.0 * sy1 / e                        # compressive yield on unloading
    a2 = a1 + (ec - e2) * e / (e + h)
    sy2 = fy + h * a2
    s2 = -sy2
    et_reyield = e2 + (sy2 - s2) / e               # tensile re-yield
    a3 = a2 + (e3 - et_reyield) * e / (e + h)

    def leg1(x):
        return np.where(x <= ey, e * x, fy + et * (x - ey)), np.maximum(0.0, (e * x - fy) / (e + h))

    def leg2(x):
        s = np.where(x >= ec, sy1 + e * (x - e1), -sy1 + et * (x - ec))
        return s, np.where(x >= ec, a1, a1 + (ec - x) * e / (e + h))

    def leg3(x):
        s = np.where(x <= et_reyield, s2 + e * (x - e2), sy2 + et * (x - et_reyield))
        return s, np.where(x <= et_reyield, a2, a2 + (x - et_reyield) * e / (e + h))

    return leg1, leg2, leg3, (a1, a2, a3), (ec, et_reyield)


@pytest.mark.parametrize("hardening", [1500.0, 0.0])
def test_bar_alone_tension_compression_cycle_exact(hardening):
    m = SteelMaterial(hardening_modulus=hardening)
    length = 120.0
    el, _ = straight_bar(1, length, material=m)
    e1v = el.frame[0, 0]
    a = SEC.area
    ey = m.yield_strain
    path = {"e1": 3.0 * ey, "e2": -4.0 * ey, "e3": 5.0 * ey}
    leg1, leg2, leg3, alphas, _ = uniaxial_expected(m, path)
    legs = [(np.linspace(0.0, path["e1"], 37)[1:], leg1),
            (np.linspace(path["e1"], path["e2"], 53)[1:], leg2),
            (np.linspace(path["e2"], path["e3"], 61)[1:], leg3)]
    state = SteelState.for_elements(el)
    theta = np.zeros((2, 3))
    f_prev = np.zeros(12)
    q_prev = np.zeros(12)
    work_of_forces = 0.0
    for strains, leg in legs:
        got_n, got_a = [], []
        for eps in strains:
            u = np.zeros((2, 3))
            u[1] = eps * length * e1v
            out = forces(el, u, theta, state)
            q = np.concatenate([u[0], theta[0], u[1], theta[1]])
            f = np.concatenate([out[0], out[1]])
            work_of_forces += 0.5 * np.dot(f_prev + f, q - q_prev)
            f_prev, q_prev = f, q
            # the bar force acts along e1 only: node j gets +N e1, node i −N e1, no moments
            n = float(np.dot(out[1, :3], e1v))
            assert np.abs(out[1, :3] - n * e1v).max() <= 1e-12 * m.yield_stress * a
            assert np.abs(out[0, :3] + out[1, :3]).max() <= 1e-12 * m.yield_stress * a
            assert np.abs(out[:, 3:]).max() <= 1e-12 * m.yield_stress * a * D
            got_n.append(n)
            got_a.append(state.fibre_hardening[0].max())
            assert abs(state.axial_force[0] - n) <= 1e-12 * m.yield_stress * a
        sig, alpha = leg(strains)
        assert np.abs(np.array(got_n) - sig * a).max() <= 1e-10 * m.yield_stress * a
        assert np.abs(np.array(got_a) - alpha).max() <= 1e-10 * ey
    # all fibres in the same state; accumulated α and plastic work vs the closed form
    a3 = alphas[2]
    assert np.ptp(state.fibre_hardening[0]) <= 1e-15
    assert abs(state.fibre_hardening[0, 0] - a3) <= 1e-10 * a3
    wp_exact = a * length * (m.yield_stress * a3 + 0.5 * hardening * a3 * a3)
    assert abs(state.plastic_work[0] / wp_exact - 1.0) <= 1e-10
    # Σ internal_work equals the trapezoidal work of the internal forces
    assert abs(state.internal_work[0] / work_of_forces - 1.0) <= 1e-12
    # energy balance: W_int ≈ elastic energy + plastic work (trapezoid error only at the kinks)
    sig = state.fibre_stress[0, 0]
    w_el = 0.5 * a * length * sig * sig / m.youngs_modulus
    assert abs(state.internal_work[0] - (w_el + state.plastic_work[0])) \
        <= 2e-3 * state.internal_work[0]


def test_tangent_slopes_from_finite_differences():
    """dN/dε = E A elastic (first loading and unloading), E H/(E + H) A while yielding."""
    m = STEEL
    length = 80.0
    el, _ = straight_bar(1, length, material=m)
    e1v = el.frame[0, 0]
    a = SEC.area
    ey = m.yield_strain

    def n_of(eps, state):
        u = np.zeros((2, 3))
        u[1] = eps * length * e1v
        trial = state.copy()
        out = forces(el, u, np.zeros((2, 3)), state, trial)
        return float(np.dot(out[1, :3], e1v))

    virgin = SteelState.for_elements(el)
    h = 1e-4 * ey
    slope_el = (n_of(0.5 * ey + h, virgin) - n_of(0.5 * ey - h, virgin)) / (2 * h)
    slope_pl = (n_of(2.0 * ey + h, virgin) - n_of(2.0 * ey - h, virgin)) / (2 * h)
    assert abs(slope_el / (m.youngs_modulus * a) - 1.0) < 1e-8
    assert abs(slope_pl / (m.tangent_modulus * a) - 1.0) < 1e-8
    loaded = virgin.copy()           # committed plastic state at ε = 2 ε_y
    forces(el, np.array([[0, 0, 0], 2.0 * ey * length * e1v]), np.zeros((2, 3)), virgin,
           loaded)
    assert loaded.fibre_hardening.min() > 0.0
    slope_un = (n_of(1.9 * ey + h, loaded) - n_of(1.9 * ey - h, loaded)) / (2 * h)
    assert abs(slope_un / (m.youngs_modulus * a) - 1.0) < 1e-8


# ----------------------------------------------------------------------------------------------
# cantilever vs beam theory; stiffness = Jacobian
# ----------------------------------------------------------------------------------------------

def cantilever_tip(el, tip_load):
    k = assemble(el)
    free = np.arange(6, 6 * el.n_nodes)
    f = np.zeros(6 * el.n_nodes)
    f[-6:] = tip_load
    q = np.zeros_like(f)
    q[free] = np.linalg.solve(k[np.ix_(free, free)], f[free])
    return q[-6:]


@pytest.mark.parametrize("total_length", [1000.0, 60.0])
def test_cantilever_bending_both_planes_and_torsion(total_length):
    n_el = 20
    el, _ = straight_bar(n_el, total_length)
    e1v, e2v, e3v = el.frame[0]
    e_mod, g_mod = STEEL.youngs_modulus, STEEL.shear_modulus
    inertia = math.pi * D ** 4 / 64.0
    a_s = 0.9 * math.pi * D * D / 4.0
    lt = total_length
    p = 10.0
    defl = p * lt ** 3 / (3 * e_mod * inertia) + p * lt / (g_mod * a_s)   # Timoshenko
    rot = p * lt ** 2 / (2 * e_mod * inertia)
    errors = {}
    # load along e2: u2 = defl, θ3 = +rot (θ3 = du2/ds for γ = 0)
    tip = cantilever_tip(el, np.r_[p * e2v, 0, 0, 0])
    errors["u2"] = np.dot(tip[:3], e2v) / defl - 1.0
    errors["theta3"] = np.dot(tip[3:], e3v) / rot - 1.0
    # load along e3: u3 = defl, θ2 = −rot
    tip = cantilever_tip(el, np.r_[p * e3v, 0, 0, 0])
    errors["u3"] = np.dot(tip[:3], e3v) / defl - 1.0
    errors["theta2"] = -np.dot(tip[3:], e2v) / rot - 1.0
    # torsion
    t = 1000.0
    tip = cantilever_tip(el, np.r_[0, 0, 0, t * e1v])
    errors["twist"] = np.dot(tip[3:], e1v) / (t * lt / (g_mod * 2 * inertia)) - 1.0
    # tip moment about e3: exact θ3 = M L/(EI), u2 = M L²/(2EI)
    mm = 1.0e4
    tip = cantilever_tip(el, np.r_[0, 0, 0, mm * e3v])
    errors["moment_theta3"] = np.dot(tip[3:], e3v) / (mm * lt / (e_mod * inertia)) - 1.0
    errors["moment_u2"] = np.dot(tip[:3], e2v) / (mm * lt ** 2 / (2 * e_mod * inertia)) - 1.0
    for name, err in errors.items():
        assert abs(err) < 1e-2, (name, err)
    # torsion and the constant-moment case are exact for this element (up to the solve's
    # round-off; the slender case has cond(K) ~ 1e10)
    assert abs(errors["twist"]) < 1e-8 and abs(errors["moment_theta3"]) < 1e-8


def test_element_stiffness_is_jacobian_of_bar_forces():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(4, 3)) * 50.0
    conn = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    sec2 = FibreSection.circular(diameter=16.0, n_rings=3, n_per_ring=6)
    el = BarElements.from_nodes(x, conn, [SEC, sec2], [STEEL, SteelMaterial(youngs_modulus=1.9e5)],
                                element_section=np.array([0, 1, 0, 1]),
                                element_material=np.array([1, 0, 0, 1]))
    k = assemble(el)
    assert np.abs(k - k.T).max() <= 1e-14 * np.abs(k).max()
    state = SteelState.for_elements(el)
    u0 = rng.normal(size=(4, 3)) * 1e-4
    t0 = rng.normal(size=(4, 3)) * 1e-6
    q0 = np.concatenate([u0, t0], axis=1).ravel()
    jac = np.zeros_like(k)
    for c in range(q0.size):
        for sgn in (1.0, -1.0):
            h = 1e-6 if c % 6 < 3 else 1e-8
            q = q0.copy()
            q[c] += sgn * h
            qq = q.reshape(4, 6)
            f = forces(el, qq[:, :3], qq[:, 3:], state, state.copy()).ravel()
            jac[:, c] += sgn * f / (2 * h)
    assert np.abs(jac - k).max() <= 1e-7 * np.abs(k).max()
    f0 = forces(el, u0, t0, state, state.copy()).ravel()
    assert np.abs(f0 - k @ q0).max() <= 1e-12 * np.abs(k).max() * np.abs(q0).max()


# ----------------------------------------------------------------------------------------------
# rigid-body motions, mass sums
# ----------------------------------------------------------------------------------------------

def test_rigid_body_motion_gives_zero_strain_and_force():
    rng = np.random.default_rng(7)
    x = rng.normal(size=(6, 3)) * 100.0
    conn = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 0], [0, 3]])
    el = BarElements.from_nodes(x, conn, SEC, STEEL)
    omega = rng.normal(size=3) * 1e-3
    c = rng.normal(size=3)
    u = c + np.cross(omega, x)
    theta = np.tile(omega, (6, 1))
    state = SteelState.for_elements(el)
    out = forces(el, u, theta, state)
    scale = STEEL.youngs_modulus * SEC.area * np.abs(omega).max()   # N for a strain of |ω|
    assert np.abs(out).max() <= 1e-12 * scale * max(1.0, np.abs(x).max())
    assert np.abs(st.element_strains(u, theta, el)).max() <= 1e-15
    assert np.abs(state.strain).max() <= 1e-15
    k = assemble(el)
    q = np.concatenate([u, theta], axis=1).ravel()
    assert np.abs(k @ q).max() <= 1e-12 * np.abs(k).max() * np.abs(q).max()


def test_mass_and_rotational_inertia_sums():
    n_el, lt = 7, 350.0
    for direction in (np.array([1.0, 0.0, 0.0]), SKEW):
        el, _ = straight_bar(n_el, lt, direction=direction)
        mass, rot = st.lumped_mass(el)
        rho, a, i = STEEL.density, SEC.area, SEC.inertia_3
        assert abs(mass.sum() / (rho * a * lt) - 1.0) < 1e-14
        assert abs(mass[0] / (rho * a * lt / (2 * n_el)) - 1.0) < 1e-14
        e1v, e2v, e3v = el.frame[0]
        expect = rho * lt * (2 * i * e1v ** 2 + i * e2v ** 2 + i * e3v ** 2)
        assert np.abs(rot.sum(axis=0) / expect - 1.0).max() < 1e-13
    # along x: ρ J L about x, ρ I L about y and z
    el, _ = straight_bar(n_el, lt, direction=np.array([1.0, 0.0, 0.0]))
    _, rot = st.lumped_mass(el, rotational_inertia_scaling=4.0)
    assert np.allclose(rot.sum(axis=0), 4.0 * STEEL.density * lt * np.array(
        [2 * SEC.inertia_3, SEC.inertia_2, SEC.inertia_3]), rtol=1e-13, atol=0)


# ----------------------------------------------------------------------------------------------
# pure bending: first yield and plastic moment of the fibre section
# ----------------------------------------------------------------------------------------------

def test_pure_bending_first_yield_and_plastic_moment():
    m = SteelMaterial(hardening_modulus=0.0)
    length = 50.0
    el, _ = straight_bar(1, length, material=m)
    _, e2v, e3v = el.frame[0]
    y = SEC.fibre_y
    i3 = SEC.inertia_3
    y_max = np.abs(y).max()
    fy = m.yield_stress

    def bend(kappa, state):
        # θ_j = κ L e3, u_j = (κ L²/2) e2 so that γ2 = 0: uniform curvature κ3 = κ
        u = np.zeros((2, 3))
        u[1] = 0.5 * kappa * length ** 2 * e2v
        th = np.zeros((2, 3))
        th[1] = kappa * length * e3v
        out = forces(el, u, th, state)
        return out

    ky = m.yield_strain / y_max
    # first yield: M3 = f_y I / y_max = f_y I/(d/2) · (d/2)/y_max, all fibres still elastic
    st0 = SteelState.for_elements(el)
    out = bend(ky, st0)
    m_first = fy * i3 / y_max
    assert abs(st0.moments[0, 2] / m_first - 1.0) < 1e-12
    assert abs(np.abs(st0.fibre_stress).max() / fy - 1.0) < 1e-12
    assert st0.fibre_hardening.max() <= 1e-12 * m.yield_strain      # at yield (round-off)
    # the end moments are ±M3 about e3 (no shear force)
    assert np.abs(out[1, 3:] - st0.moments[0, 2] * e3v).max() <= 1e-10 * m_first
    assert np.abs(st0.shear_force).max() <= 1e-9 * m_first / length
    # monotone moment–curvature tends to Σ A_f |y| f_y and reaches it once every fibre yields
    m_p = SEC.plastic_moment(fy, axis=3)
    state = SteelState.for_elements(el)
    k_all = 1.01 * m.yield_strain / np.abs(y).min()      # every fibre beyond its yield strain
    kappas = np.linspace(0.0, 1.2 * k_all, 61)[1:]
    moments = []
    for kap in kappas:
        bend(kap, state)
        moments.append(state.moments[0, 2])
    moments = np.array(moments)
    assert np.all(np.diff(moments) >= -1e-9 * m_p) and moments.max() <= m_p * (1 + 1e-12)
    assert abs(moments[-1] / m_p - 1.0) < 1e-12
    assert np.all(state.fibre_hardening > 0.0)
    assert np.all(st.steel_report(el, state).yielded)
    # plastic work in bending equals Σ A_f L f_y α_f for H = 0 (≥ 0)
    wp = np.sum(SEC.fibre_area * length * fy * state.fibre_hardening[0])
    assert abs(state.plastic_work[0] / wp - 1.0) < 1e-12


# ----------------------------------------------------------------------------------------------
# twin, in place, report
# ----------------------------------------------------------------------------------------------

def random_mesh(rng):
    x = rng.normal(size=(8, 3)) * 60.0
    conn = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 6], [6, 7], [7, 0], [2, 6]])
    sec2 = FibreSection.circular(diameter=8.0, n_rings=1, n_per_ring=6)
    mats = [STEEL, SteelMaterial(yield_stress=500.0, hardening_modulus=0.0, poisson_ratio=0.25)]
    el = BarElements.from_nodes(x, conn, [SEC, sec2], mats,
                                element_section=rng.integers(0, 2, size=9),
                                element_material=rng.integers(0, 2, size=9),
                                reference_vector=np.array([0.3, -0.2, 1.0]))
    return el


@pytest.mark.parametrize("amplitude", [1e-5, 3e-3])   # elastic, yielding
def test_kernel_equals_twin(amplitude):
    rng = np.random.default_rng(11)
    el = random_mesh(rng)
    state = SteelState.for_elements(el)
    for step in range(6):
        u = rng.normal(size=(8, 3)) * amplitude * 60.0
        th = rng.normal(size=(8, 3)) * amplitude
        ref_out, ref = twin_bar_forces(u, th, el, state)
        new = state.copy()
        out = forces(el, u, th, state, new)
        scale = np.abs(ref_out).max()
        assert np.abs(out - ref_out).max() <= 1e-12 * scale
        for k, v in ref.items():
            got = getattr(new, k)
            assert np.abs(got - v).max() <= 1e-12 * max(np.abs(v).max(), 1e-300), k
        state = new
    yielded = st.steel_report(el, state).yielded
    if amplitude > 1e-4:
        assert yielded.all() and np.all(state.plastic_work > 0.0)
    else:
        assert not yielded.any() and np.all(state.plastic_work == 0.0)


def test_in_place_equals_out_of_place():
    rng = np.random.default_rng(5)
    el = random_mesh(rng)
    a = SteelState.for_elements(el)
    b = a.copy()
    for step in range(5):
        u = rng.normal(size=(8, 3)) * 0.2
        th = rng.normal(size=(8, 3)) * 3e-3
        fa = forces(el, u, th, a)                 # in place
        nb = b.copy()
        fb = forces(el, u, th, b, nb)             # out of place
        b = nb
        assert np.array_equal(fa, fb)
        for k in ("fibre_stress", "fibre_plastic_strain", "fibre_hardening", "strain",
                  "axial_force", "moments", "shear_force", "internal_work", "plastic_work"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert st.steel_report(el, a).yielded.any()
    # bar_forces adds into out
    out = np.ones((el.n_nodes, 6))
    st.bar_forces(np.zeros((8, 3)), np.zeros((8, 3)), el, SteelState.for_elements(el),
                  SteelState.for_elements(el), out)
    assert np.all(out == 1.0)


def test_report_axial_stress_and_input_errors():
    el, x = straight_bar(2, 100.0)
    state = SteelState.for_elements(el)
    u = np.outer(np.linspace(0, 1, 3), 0.05 * el.frame[0, 0])   # ε = 5e-4, elastic
    forces(el, u, np.zeros((3, 3)), state)
    rep = st.steel_report(el, state)
    assert np.allclose(rep.axial_stress, STEEL.youngs_modulus * 5e-4, rtol=1e-12, atol=0)
    assert np.allclose(rep.max_fibre_stress, STEEL.youngs_modulus * 5e-4, rtol=1e-12, atol=0)
    assert not rep.yielded.any() and np.all(rep.max_plastic_strain == 0.0)
    with pytest.raises(InputError, match="u must be"):
        st.bar_forces(np.zeros((2, 3)), np.zeros((3, 3)), el, state, state, np.zeros((3, 6)))
    with pytest.raises(InputError, match="reference_vector"):
        BarElements.from_nodes(x, np.array([[0, 1]]), SEC, STEEL, reference_vector=SKEW)
    with pytest.raises(InputError, match="zero length"):
        BarElements.from_nodes(np.zeros((2, 3)), np.array([[0, 1]]), SEC, STEEL)


# ----------------------------------------------------------------------------------------------
# explicit time step
# ----------------------------------------------------------------------------------------------

def exact_critical_step(el, scaling=1.0):
    k = assemble(el)
    mass, rot = st.lumped_mass(el, rotational_inertia_scaling=scaling)
    mdiag = np.concatenate([np.repeat(mass[:, None], 3, axis=1), rot], axis=1).ravel()
    s = 1.0 / np.sqrt(mdiag)
    lam = np.linalg.eigvalsh(s[:, None] * k * s[None, :])
    return 2.0 / math.sqrt(lam.max())


@pytest.mark.parametrize("elem_length", [10.0, 40.0])
def test_time_step_bounds(elem_length):
    n_el = 8
    el, _ = straight_bar(n_el, n_el * elem_length)
    ts = st.bar_time_step(el)
    dt_exact = exact_critical_step(el)
    c = STEEL.wave_speed
    assert abs(ts.dt_axial / (elem_length / c) - 1.0) < 1e-12
    i, a_s = SEC.inertia_3, SEC.shear_area
    assert abs(ts.dt_shear_rotation / (2 * math.sqrt(STEEL.density * i / (STEEL.shear_modulus
                                                                          * a_s))) - 1.0) < 1e-12
    # Gershgorin and the element-by-element bound are lower bounds of the exact critical step
    assert ts.gershgorin.dt_critical <= dt_exact * (1 + 1e-12)
    assert ts.gershgorin.dt_critical <= ts.dt_element * (1 + 1e-12)
    assert ts.dt_element <= dt_exact * (1 + 1e-12)
    # the exact step is at most the axial bound L/c (the highest axial chain mode is ≈ 2c/L)
    assert dt_exact <= ts.dt_axial * 1.02
    # scaling the rotational inertia lifts the rotational rows above a target step
    # (measured: s = 1.62 for L = 10 mm, 22.6 for L = 40 mm)
    target = 0.9 * elem_length / c
    s = st.required_rotational_inertia_scaling(el, target)
    assert s > 1.0
    ts2 = st.bar_time_step(el, rotational_inertia_scaling=s)
    rs = st.stiffness_row_sums(el)
    _, rot = st.lumped_mass(el, rotational_inertia_scaling=s)
    assert 2.0 / math.sqrt(np.max(rs[:, 3:] / rot)) >= target * (1 - 1e-12)
    dt_exact_s = exact_critical_step(el, s)
    assert dt_exact_s >= ts2.dt_element * (1 - 1e-12) >= target
    assert ts2.gershgorin.dt_critical <= dt_exact_s
