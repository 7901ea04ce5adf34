"""Drake's log lines that are not for the user's console (pydrake sends Drake's log to Python's
`logging` logger "drake")."""

from __future__ import annotations

import contextlib
import logging


@contextlib.contextmanager
def drake_info_hidden():
    """Drake's INFO lines hidden while the block runs: SceneGraphCollisionChecker's "Allocating
    contexts to support implicit context parallelism" (every vp_apf_plus and diffik_qp run), Meshcat's
    "listening for connections at ..." (our commands print the URL themselves where it matters).
    Warnings pass, and the logger's level is restored."""
    log = logging.getLogger("drake")
    level = log.level
    log.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        log.setLevel(level)
