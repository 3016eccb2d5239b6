# SPDX-License-Identifier: MIT
"""Input/output: HDF5 specimens, ParaView exports, atomic file writes."""
