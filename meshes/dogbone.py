# SPDX-License-Identifier: MIT
"""Dog-bone tension specimen of the benchmark: `python meshes/dogbone.py --mix benchmark --seed 1 -o dogbone.h5`."""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import main  # noqa: E402

SHAPE = "dogbone"
DEFAULT_SIZE = ["150", "50", "150", "60", "10"]


def build(mix="benchmark", seed=1, size=None):
    """Return the generated :class:`~hcg_fe2.geometry.specimen.Specimen`."""
    from hcg_fe2.geometry.mix import get_mix
    from hcg_fe2.geometry.shapes import make_shape
    from hcg_fe2.geometry.specimen import generate_specimen

    size = DEFAULT_SIZE if size is None else size
    return generate_specimen(get_mix(mix), make_shape(SHAPE, size), seed)


if __name__ == "__main__":
    main(SHAPE, DEFAULT_SIZE, __doc__)
