# SPDX-License-Identifier: MIT
"""Homogenization coarse graining (HCG): identification of coarse-grained LDPM facet parameters.

Modules: ``calibration`` (loading histories, FS targets, CG responses with common seeds, the
least-squares identification, size rules and the critical-size estimate), ``run`` (the
``hcg-fe2 cg-calibrate`` runner) and ``presets`` (a finished run installed as a named CG material
preset, and the table of the installed presets).
The coarse-grained mix itself is :meth:`hcg_fe2.geometry.mix.MixDesign.coarsened`.
"""
