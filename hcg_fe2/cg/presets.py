# SPDX-License-Identifier: MIT
"""Coarse-grained (CG) material presets: install a finished calibration run as a preset, and tabulate them.

A CG preset is a folder ``hcg_fe2/data/cg_materials/NAME/`` holding the small report files of an
``hcg-fe2 cg-calibrate`` run folder; ``hcg_fe2.ldpm.material`` reads it lazily
(``get_material("C30-CG2.5")``). See docs/hcg_calibration.md, 'Coarse-grained material presets'.

* :func:`install_preset` — copy a converged run folder into a preset folder (refuses a run whose
  optimizer stopped on the evaluation cap);
* :func:`preset_rows` — one :class:`PresetRow` per installed preset: identified parameters next
  to the FS ones, ratios, and the critical size estimated from the FS tension target.
"""
from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from hcg_fe2.cg.calibration import critical_size_estimate, Targets
from hcg_fe2.errors import InputError
from hcg_fe2.ldpm.material import CG_MATERIALS_DIR, CG_PRESET_FILE, cg_presets, load_cg_preset, MATERIAL_PRESETS

__all__ = ["PRESET_FILES", "OPTIONAL_PRESET_FILES", "install_preset", "PresetRow", "preset_rows"]

#: Files every preset holds (copied from the run folder).
PRESET_FILES = (CG_PRESET_FILE, "evaluations.csv", "fit.png")
#: Copied when present: the ``[material]`` table and the FS targets (a few kB; the critical
#: size of :func:`preset_rows` is estimated from them).
OPTIONAL_PRESET_FILES = ("cg_material.toml", "targets.h5")
#: Largest file :func:`install_preset` copies, bytes (the preset folders ship with the package).
MAX_FILE_BYTES = 2_000_000


def install_preset(run_folder, name: str, dest=None, *, overwrite: bool = False) -> Path:
    """Copy the report of a finished calibration run into ``dest/NAME/`` (default: the shipped
    ``hcg_fe2/data/cg_materials``) and return that folder.

    Raises:
        InputError: missing report files, a run that did not converge (optimizer status 0: the
            evaluation cap was reached), a name of a fine-scale preset, an existing preset
            (without ``overwrite``), or a file larger than ``MAX_FILE_BYTES``.
    """
    src = Path(run_folder)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\ ") or name.startswith("."):
        raise InputError(f"preset name {name!r} must be a non-empty folder name without spaces or slashes, "
                         "e.g. C30-CG2.5")
    if name.lower() in {k.lower() for k in MATERIAL_PRESETS}:
        raise InputError(f"preset name {name!r} is a fine-scale material preset; use e.g. {name}-CG2.5")
    missing = [f for f in PRESET_FILES if not (src / f).is_file()]
    if missing:
        raise InputError(f"{src} is not a finished calibration run folder: missing {', '.join(missing)}")
    preset = load_cg_preset(src)
    if not preset.converged:
        raise InputError(f"the calibration in {src} did not converge (optimizer status {preset.optimizer_status}: "
                         f"{preset.optimizer_message}); rerun it with a larger optimizer.max_evaluations")
    files = list(PRESET_FILES) + [f for f in OPTIONAL_PRESET_FILES if (src / f).is_file()]
    for f in files:
        size = (src / f).stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(f"{src / f} has {size} bytes (> {MAX_FILE_BYTES}): not a small report file")
    root = Path(dest) if dest is not None else CG_MATERIALS_DIR
    out = root / name
    if out.exists() and not overwrite:
        raise InputError(f"CG preset folder {out} exists already (overwrite to replace it)")
    tmp = root / f".{name}.installing"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for f in files:
        shutil.copy2(src / f, tmp / f)
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)
    load_cg_preset(out)            # readable as a preset
    return out


@dataclass
class PresetRow:
    """One installed CG preset, for the table of :func:`preset_rows`.

    Attributes:
        name, base_mix, coarse_graining_factor, box_length: from the preset.
        min_aggregate_diameter, max_aggregate_diameter: CG d0, da, mm.
        parameters: identified {name: value}; fine_parameters: FS values.
        ratios: identified / FS per parameter.
        objective, initial_objective: Φ at the optimum and at the start.
        evaluations: number of objective evaluations.
        critical_size: l_cr estimated from the FS tension target (mm), None if unknown.
        max_factor: l_cr/(5·da_FS), None if unknown.
        converged: the optimizer stopped on a tolerance.
    """

    name: str
    base_mix: str
    coarse_graining_factor: float
    box_length: float
    min_aggregate_diameter: float
    max_aggregate_diameter: float
    parameters: dict
    fine_parameters: dict
    ratios: dict
    objective: float
    initial_objective: float
    evaluations: int
    critical_size: float | None
    max_factor: float | None
    converged: bool


def preset_rows(extra=None) -> list:
    """The installed CG presets (:func:`hcg_fe2.ldpm.material.cg_presets`), sorted by base mix and n."""
    rows = []
    for p in cg_presets(extra).values():
        data = json.loads(p.path.read_text(encoding="utf-8"))
        l_cr = n_max = None
        h5 = p.path.parent / "targets.h5"
        if h5.is_file():
            t = Targets.load(h5)
            for h, r in zip(t.histories, t.responses):
                if h.type == "uniaxial_tension":
                    try:
                        l_cr = critical_size_estimate(r, t.box_length).length
                    except InputError:
                        pass
            if l_cr is not None:
                n_max = l_cr / (5.0 * p.max_aggregate_diameter / p.coarse_graining_factor)
        rows.append(PresetRow(p.name, p.base_mix, p.coarse_graining_factor, p.box_length, p.min_aggregate_diameter,
                              p.max_aggregate_diameter, dict(p.parameters), dict(p.fine_parameters),
                              {k: v / p.fine_parameters[k] for k, v in p.parameters.items() if p.fine_parameters.get(k)},
                              float(data["objective"]), float(data["initial_objective"]), len(data["evaluations"]),
                              l_cr, n_max, p.converged))
    return sorted(rows, key=lambda r: (r.base_mix, r.coarse_graining_factor, r.name))
