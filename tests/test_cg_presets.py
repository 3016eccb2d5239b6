# SPDX-License-Identifier: MIT
"""Coarse-grained (CG) material presets (docs/hcg_calibration.md, 'Coarse-grained material presets').

A preset folder holds the report of a calibration run. The tests build a temporary preset from a
run folder laid out as ``hcg-fe2 cg-calibrate`` writes it (the keys of ``calibration.json``), put
it on the search path with ``$HCG_FE2_CG_MATERIALS``, and check: the registry and the loaded
FacetMaterial equal the file, presets work wherever a ``[material]`` table is accepted, and a CG
preset with the wrong mix is refused through the real configuration paths. Shipped presets (if
any) are checked against their files too. No RVE is solved: every test takes well under a second.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import types
from pathlib import Path

import numpy as np
import pytest

from hcg_fe2.cg.presets import install_preset, preset_rows
from hcg_fe2.errors import InputError
from hcg_fe2.geometry.mix import check_material_mix, get_mix, mix_from_config
from hcg_fe2.ldpm.material import (CG_MATERIALS_DIR, CG_MATERIALS_ENV, cg_presets, FacetMaterial, get_material,
                                   material_from_config)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "demos" / "configs"
#: identified values of the fake C30, n = 2.5 run (not a real calibration: test data)
IDENTIFIED = {"tensile_strength": 2.2, "shear_tensile_strength_ratio": 4.5, "tensile_characteristic_length": 410.0}


def fake_run(folder: Path, mix="C30", n=2.5, box=250.0, status=2, identified=IDENTIFIED) -> Path:
    """A calibration run folder with the files and the calibration.json keys of hcg_fe2.cg.run."""
    folder.mkdir(parents=True)
    fine = get_material(mix)
    cg = fine.replace(**identified)
    coarse = get_mix(mix).coarsened(n)
    info = {"config": {"title": "test", "coarse_graining_factor": n,
                       "rve": {"mix": mix, "material": {"preset": mix}, "box_length": box, "seeds": [1, 2],
                               "cg_seeds": [11, 12, 13]},
                       "history": [{"type": "uniaxial_tension", "max_strain": 4.5e-4, "increments": 30}]},
            "parameters": dict(identified), "fine_parameters": {p: getattr(fine, p) for p in identified},
            "objective": 1e-3, "initial_objective": 0.2,
            "evaluations": [{"x": list(identified.values()), "objective": 1e-3, "wall_time_s": 1.0}],
            "optimizer": {"status": status, "message": "`ftol` termination condition is satisfied." if status
                          else "The maximum number of function evaluations is exceeded."},
            "coarse_mix": coarse.to_dict(), "fs_seeds": [1, 2], "cg_seeds": [11, 12, 13],
            "cg_material": cg.to_dict(), "targets": [], "wall_time_s": 10.0, "versions": {}}
    (folder / "calibration.json").write_text(json.dumps(info, indent=2))
    (folder / "evaluations.csv").write_text("# test\nevaluation,objective\n1,0.001\n")
    (folder / "fit.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    (folder / "cg_material.toml").write_text("[material]\n")
    return folder


@pytest.fixture
def preset_dir(tmp_path, monkeypatch):
    """A preset root with C30-CG2.5 (installed from a fake run) on the search path."""
    root = tmp_path / "cg_materials"
    install_preset(fake_run(tmp_path / "run"), "C30-CG2.5", root)
    monkeypatch.setenv(CG_MATERIALS_ENV, str(root))
    return root


def _check_equals_file(name, path):
    data = json.loads(Path(path).read_text())
    mat = get_material(name)
    assert isinstance(mat, FacetMaterial)
    for field in FacetMaterial.field_names():            # every field, exactly
        assert getattr(mat, field) == data["cg_material"][field], field


def test_preset_loads_and_equals_its_calibration_file(preset_dir):
    p = cg_presets()["C30-CG2.5"]
    assert (p.base_mix, p.coarse_graining_factor, p.min_aggregate_diameter, p.max_aggregate_diameter) == \
        ("C30", 2.5, 25.0, 50.0)
    assert p.box_length == 250.0 and p.fs_seeds == (1, 2) and p.cg_seeds == (11, 12, 13) and p.converged
    assert p.path == preset_dir / "C30-CG2.5" / "calibration.json"
    assert sorted(f.name for f in p.path.parent.iterdir()) == ["calibration.json", "cg_material.toml",
                                                               "evaluations.csv", "fit.png"]
    _check_equals_file("C30-CG2.5", p.path)
    assert get_material("c30-cg2.5") == get_material("C30-CG2.5")
    assert get_material("C30-CG2.5").tensile_strength == 2.2 and get_material("C30").tensile_strength == 2.5
    # usable wherever a [material] table or a preset name is accepted, with overrides
    assert material_from_config("C30-CG2.5") == get_material("C30-CG2.5")
    assert material_from_config({"preset": "C30-CG2.5", "tensile_unloading": 0.5}).tensile_unloading == 0.5
    with pytest.raises(InputError, match="unknown; allowed: .*C40.*C30-CG2.5"):
        get_material("C30-CG7")


def test_shipped_presets_equal_their_calibration_files(monkeypatch):
    """Every folder shipped in the package's preset directory is a converged preset equal to its
    calibration file, for its own coarse-grained mix; nothing else lives there (today: README only)."""
    monkeypatch.delenv(CG_MATERIALS_ENV, raising=False)
    shipped = cg_presets()
    folders = sorted(f.name for f in CG_MATERIALS_DIR.iterdir() if f.is_dir() and not f.name.startswith(("_", ".")))
    assert folders == sorted(shipped)          # every shipped folder loads as a preset
    for name, p in shipped.items():
        _check_equals_file(name, p.path)
        assert p.converged
        assert get_mix(p.base_mix).coarsened(p.coarse_graining_factor).to_dict() == p.coarse_mix


def test_search_path_argument_and_bad_folders(tmp_path):
    root = tmp_path / "extra"
    install_preset(fake_run(tmp_path / "run"), "C30-CG2.5", root)
    assert "C30-CG2.5" in cg_presets(root)                  # the extra-folder argument
    (root / "C30").mkdir()
    (root / "C30" / "calibration.json").write_text("{}")
    with pytest.raises(InputError, match="named like the fine-scale preset 'C30'"):
        cg_presets(root)


def test_install_refuses_unconverged_runs_and_clashes(tmp_path):
    capped = fake_run(tmp_path / "capped", status=0)
    with pytest.raises(InputError, match=r"did not converge \(optimizer status 0: The maximum number"):
        install_preset(capped, "C30-CG2.5", tmp_path / "root")
    assert not (tmp_path / "root" / "C30-CG2.5").exists()
    run = fake_run(tmp_path / "run")
    with pytest.raises(InputError, match="is a fine-scale material preset"):
        install_preset(run, "C35", tmp_path / "root")
    install_preset(run, "C30-CG2.5", tmp_path / "root")
    with pytest.raises(InputError, match="exists already"):
        install_preset(run, "C30-CG2.5", tmp_path / "root")
    (run / "fit.png").unlink()
    with pytest.raises(InputError, match="missing fit.png"):
        install_preset(run, "C30-CG2.5b", tmp_path / "root")


# ---------------------------------------------------------------------------------------------
# a CG preset meets a mix
# ---------------------------------------------------------------------------------------------

def test_check_material_mix_names_preset_and_mix(preset_dir):
    check_material_mix("C30-CG2.5", mix_from_config({"preset": "C30", "coarse_graining_factor": 2.5}))
    check_material_mix({"preset": "C30"}, get_mix("benchmark"))        # fine-scale presets: not checked
    check_material_mix({"normal_modulus": 1.0}, get_mix("C30"))
    with pytest.raises(InputError, match=r"^material preset 'C30-CG2.5' was calibrated for the coarse-grained mix "
                       r"C30-CG2.5 \(mix C30 coarsened by n = 2.5: d0 = 25 mm, da = 50 mm\), but the run uses mix "
                       r"C30-CG5 \(d0 = 50 mm, da = 100 mm: n = 5 relative to C30\): use mix = \{preset = \"C30\", "
                       r"coarse_graining_factor = 2.5\}$"):
        check_material_mix("C30-CG2.5", mix_from_config({"preset": "C30", "coarse_graining_factor": 5.0}))
    with pytest.raises(InputError, match=r"mix C30 \(d0 = 10 mm, da = 20 mm: n = 1 .*coarse_graining_factor = 2.5"):
        check_material_mix({"preset": "C30-CG2.5"}, get_mix("C30"))
    # C40 coarsened by 5 has the same d0, da (25, 50 mm) but another mix design
    with pytest.raises(InputError, match=r"mix C40-CG5 with the same d0, da but another mix design \(cement_content"):
        check_material_mix("C30-CG2.5", mix_from_config({"preset": "C40", "coarse_graining_factor": 5.0}))
    # a specimen without a recorded mix (Workbench import): d0 and the largest aggregate
    ok = types.SimpleNamespace(mix=None, min_diameter=25.05, diameters=np.array([0.0, 25.1, 48.0]))
    check_material_mix("C30-CG2.5", ok)
    bad = types.SimpleNamespace(mix=None, min_diameter=10.0, diameters=np.array([0.0, 10.2, 19.0]))
    with pytest.raises(InputError, match="the specimen has d0 = 10 mm and largest aggregate 19 mm"):
        check_material_mix("C30-CG2.5", bad)
    check_material_mix("C30-CG2.5", None)                              # other MPI ranks


def test_rve_config_refuses_wrong_coarsening_factor(preset_dir):
    from hcg_fe2.rve.run import resolve_config

    base = CONFIGS / "rve_uniaxial_tension.toml"
    good = ["rve.material={preset='C30-CG2.5'}", "rve.mix={preset='C30', coarse_graining_factor=2.5}",
            "rve.box_length=250.0"]
    assert resolve_config(base, good)["rve"]["material"]["preset"] == "C30-CG2.5"
    with pytest.raises(InputError, match=r"'C30-CG2.5'.*n = 2.5: d0 = 25 mm, da = 50 mm.*mix C30-CG5 \(d0 = 50 mm"):
        resolve_config(base, good[:1] + ["rve.mix={preset='C30', coarse_graining_factor=5.0}", "rve.box_length=500.0"])


def test_fe2_and_discrete_configs_refuse_wrong_mix(preset_dir):
    from hcg_fe2.discrete.run import resolve_config as discrete_config
    from hcg_fe2.fe2.run import resolve_config as fe2_config

    fe2 = CONFIGS / "fe2_prism_tension.toml"
    good = ["material.rve.material={preset='C30-CG2.5'}", "material.rve.mix={preset='C30', coarse_graining_factor=2.5}",
            "material.rve.box_length=250.0"]
    fe2_config(fe2, good)
    with pytest.raises(InputError, match="'C30-CG2.5'.*mix C30-CG2 "):
        fe2_config(fe2, [good[0], "material.rve.mix={preset='C30', coarse_graining_factor=2.0}", good[2]])
    beam = CONFIGS / "deep_beam_B10_cg.toml"
    discrete_config(beam, ["material.preset='C30-CG2.5'"])               # mix C30, n = 2.5 in the file
    with pytest.raises(InputError, match="'C30-CG2.5'.*mix C30-CG5 "):
        discrete_config(beam, ["material.preset='C30-CG2.5'",
                               "specimen.generate.mix={preset='C30', coarse_graining_factor=5.0}"])


# ---------------------------------------------------------------------------------------------
# the study script
# ---------------------------------------------------------------------------------------------

def _study():
    spec = importlib.util.spec_from_file_location("cg_calibration_study", ROOT / "benchmarks" / "cg_calibration_study.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_study_install_and_report(tmp_path, capsys, monkeypatch):
    study = _study()
    root = tmp_path / "root"
    monkeypatch.setenv(CG_MATERIALS_ENV, str(root))
    # only this test's presets: the shipped folder (C30-CG2.5, C35-CG2.5, ...) is left out
    monkeypatch.setattr("hcg_fe2.ldpm.material.CG_MATERIALS_DIR", tmp_path / "no_shipped_presets")
    assert study.main(["install", str(fake_run(tmp_path / "r25")), "--dest", str(root)]) == 0   # name from the mix
    half = {k: 0.5 * v for k, v in IDENTIFIED.items()}
    assert study.main(["install", str(fake_run(tmp_path / "r5", n=5.0, box=500.0, identified=half)), "--dest",
                       str(root)]) == 0
    assert study.main(["install", str(fake_run(tmp_path / "cap", n=4.0, status=0)), "--dest", str(root)]) == 2
    out = capsys.readouterr()
    assert "installed CG preset 'C30-CG2.5'" in out.out and "installed CG preset 'C30-CG5'" in out.out
    assert "did not converge" in out.err
    rows = preset_rows()
    assert [r.name for r in rows] == ["C30-CG2.5", "C30-CG5"]
    assert rows[1].ratios["tensile_strength"] == pytest.approx(0.5 * 2.2 / 2.5, rel=1e-12)
    assert study.main(["report"]) == 0
    text = capsys.readouterr().out
    assert "C30-CG5" in text and "2.2 (2.5)" in text
    assert "C30       σt     n = 2.5: 0.880, n = 5: 0.440" in text
    cfg = study.study_config(argparse.Namespace(
        mix="C30", n=2.5, material=None, box_length=None, fs_seeds=[1, 2], cg_seeds=[11, 12, 13], increments=30,
        tension_strain=4.5e-4, compression_strain=4.5e-3, tension_only=False, parameters=list(study.LABELS),
        max_evaluations=400, targets=None))
    assert cfg["rve"]["box_length"] == 250.0 and [h["type"] for h in cfg["history"]] == [
        "uniaxial_tension", "unconfined_compression"]
