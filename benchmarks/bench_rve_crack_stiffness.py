# SPDX-License-Identifier: MIT
"""The stiffness a cracked RVE keeps along and across its crack, against the local continua.

``.venv/bin/python benchmarks/bench_rve_crack_stiffness.py [--strain 6e-4] [--increments 60]``

The RVE of the notched-beam study (``benchmarks/bench_fe2_regularization.py``: benchmark mix,
preset A, L = 48 mm, seed 1) is driven in uniaxial strain along x (all other strains 0) to
``--strain``, past its peak, in ``--increments`` equal increments; then, from that committed
state, three probes are evaluated without committing them:

* a strain along the crack plane, Δε_zz;
* shear across the crack, Δε_xz = 1e-5 … 3e-4 (secant Δσ_xz / (C44 Δε_xz), Mandel C44 = 2G);
* unloading, Δε_xx = −1e-6 … −3e-5 (secant Δσ_xx / (C11 Δε_xx)), against the scalar secant
  g = σ:ε / (ε:C:ε) of the committed state: a damage material unloads with g, a plastic one
  with 1 (the two ``[material] crack_band_split`` choices, docs/fe2.md "Post-peak crack band");

and the same for the three local continua with the RVE's uniaxial-stress tension curve along x
(``RankineDamage``: isotropic damage; ``FixedSmearedCrack``: a fixed crack with full shear
retention; ``MicroplaneDamage``: damage on 21 directions, matched to the curve's peak). Prints
σ_xx and its peak, the committed tangent's D_xx, D_zz, D_xzxz over the elastic C, and the
secant ratios of the probes. The crack band of docs/fe2.md ("Objective softening")
lets a band cell open its crack by its own strain; what the cell's material keeps along and across
that crack decides how much stress a P1 band cell transfers through strain components that are
not the opening (stress locking; docs/fe2.md, "What the RVE's crack keeps and the continuum's
does not"). One process, about 20 s.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_fe2_regularization import rankine_parameters  # noqa: E402
from hcg_fe2.fe2.analytic_materials import FixedSmearedCrack, MicroplaneDamage, RankineDamage  # noqa: E402
from hcg_fe2.fe2.rve_material import RVELibrary, RVEMaterial  # noqa: E402
from hcg_fe2.geometry.mix import get_mix  # noqa: E402
from hcg_fe2.ldpm.material import get_material  # noqa: E402
from hcg_fe2.rve.spec import RVESpec  # noqa: E402

SHEARS = (1e-5, 3e-5, 1e-4, 3e-4)
UNLOADS = (1e-6, 1e-5, 3e-5)


def probe(material, strain_end, increments, C):
    """Drive ``material`` (one point) in uniaxial strain to ``strain_end``; return σ_xx at the
    end, its peak, the tangent ratios (xx, zz, xzxz) and the secant ratios of the ε_zz probe and
    of the shear probes."""
    peak = 0.0
    for i in range(1, increments + 1):
        e = np.zeros((1, 6))
        e[0, 0] = strain_end * i / increments
        r = material.update(e)
        if not np.all(r.ok):
            raise SystemExit(f"{material.name}: increment {i} failed")
        material.advance()
        peak = max(peak, float(r.stress[0][0]))
    s0 = np.array(r.stress[0])
    D = np.array(r.tangent[0]).reshape(6, 6)
    out = {"sxx": s0[0], "peak": peak, "tangent": (D[0, 0] / C[0, 0], D[2, 2] / C[2, 2], D[4, 4] / C[4, 4])}
    ez = e.copy()
    ez[0, 2] = 1e-5
    out["parallel"] = (float(material.update(ez).stress[0][2]) - s0[2]) / (C[2, 2] * 1e-5)
    sec = []
    for g in SHEARS:
        es = e.copy()
        es[0, 4] = np.sqrt(2.0) * g          # Mandel √2 ε_xz
        r2 = material.update(es)
        sec.append((float(r2.stress[0][4]) - s0[4]) / (C[4, 4] * np.sqrt(2.0) * g))
    out["shear"] = sec
    out["secant"] = float(s0 @ e[0]) / float(e[0] @ C @ e[0])
    unl = []
    for d in UNLOADS:
        eu = e.copy()
        eu[0, 0] -= d
        unl.append((float(material.update(eu).stress[0][0]) - s0[0]) / (-C[0, 0] * d))
    out["unloading"] = unl
    material.update(e)                       # leave the trial at the committed state
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--strain", type=float, default=6e-4, help="uniaxial strain ε_xx at which the crack is probed (> 0)")
    ap.add_argument("--increments", type=int, default=60, help="increments to --strain (≥ 1)")
    args = ap.parse_args(argv)
    if not (args.strain > 0.0 and np.isfinite(args.strain)) or args.increments < 1:
        ap.error(f"--strain = {args.strain:g} must be > 0 and --increments = {args.increments} ≥ 1")
    spec = RVESpec(mix=get_mix("benchmark"), material=get_material("A"), box_length=48.0, seed=1, realizations=1,
                   solver={"backend": "superlu", "max_cuts": 8, "newton_retry": True, "keep_factorization": False})
    lib = RVELibrary(spec)
    C = lib.realization(spec.seed).elastic.tangent
    curve = rankine_parameters(spec)
    rows = {"RVE (L = 48 mm)": probe(RVEMaterial(lib, 1, np.array([0]), None), args.strain, args.increments, C),
            "RankineDamage": probe(RankineDamage(*curve, 1), args.strain, args.increments, C),
            "FixedSmearedCrack": probe(FixedSmearedCrack(*curve, 1), args.strain, args.increments, C),
            "MicroplaneDamage": probe(MicroplaneDamage.matched(*curve, 1), args.strain, args.increments, C)}
    print(f"uniaxial strain ε_xx = {args.strain:.2e} ({args.increments} increments), ratios to the RVE's elastic C "
          f"(C_xx = {C[0, 0]:.0f}, C_zz = {C[2, 2]:.0f}, C_xzxz = {C[4, 4]:.0f} MPa)")
    print("  material            σxx / peak (MPa)   tangent xx / zz / xzxz    Δε_zz secant   shear secant at ε_xz = "
          + " / ".join(f"{g:.0e}" for g in SHEARS) + "   secant g   unloading secant at Δε_xx = "
          + " / ".join(f"-{d:.0e}" for d in UNLOADS))
    for name, o in rows.items():
        print(f"  {name:18s}  {o['sxx']:6.3f} / {o['peak']:5.3f}    {o['tangent'][0]:6.3f} / {o['tangent'][1]:5.3f} / "
              f"{o['tangent'][2]:5.3f}     {o['parallel']:6.3f}        " + " / ".join(f"{x:.3f}" for x in o["shear"])
              + f"          {o['secant']:.3f}      " + " / ".join(f"{x:.3f}" for x in o["unloading"]))


if __name__ == "__main__":
    main()
