# SPDX-License-Identifier: MIT
"""Logging set-up for command-line tools and demos: one handler, rank-0 only under MPI.

Library modules only call ``logging.getLogger(__name__)``; they never print.
"""
from __future__ import annotations

import logging
import sys


class _RankFilter(logging.Filter):
    def __init__(self, rank: int):
        super().__init__()
        self.rank = rank

    def filter(self, record):
        return self.rank == 0


def setup_logging(level: str = "INFO", comm=None) -> logging.Logger:
    """Install a stderr handler on the ``hcg_fe2`` logger that prints on rank 0 only."""
    rank = 0 if comm is None else comm.rank
    logger = logging.getLogger("hcg_fe2")
    logger.handlers.clear()
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("[hcg_fe2] %(message)s"))
    handler.addFilter(_RankFilter(rank))
    logger.addHandler(handler)
    logger.setLevel(getattr(logging, str(level).upper(), logging.INFO))
    logger.propagate = False
    # libraries that call logging.basicConfig (FFCx JIT builds) would print INFO lines on every rank
    logging.getLogger().setLevel(logging.WARNING)
    return logger
