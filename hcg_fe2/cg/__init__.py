# SPDX-License-Identifier: MIT
"""Homogenization coarse graining (HCG): identification of coarse-grained LDPM facet parameters.

Modules: ``calibration`` (loading histories, FS targets, CG responses with common seeds, the
least-squares identification, size rules) and ``run`` (the ``hcg-fe2 cg-calibrate`` runner).
The coarse-grained mix itself is :meth:`hcg_fe2.geometry.mix.MixDesign.coarsened`.
"""
