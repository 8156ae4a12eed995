"""Logging set-up and per-stage timing.

All progress goes through the ``frontex_sfm`` logger; ``--quiet`` raises its level to WARNING.
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from typing import Iterator

LOGGER_NAME = "frontex_sfm"
log = logging.getLogger(LOGGER_NAME)


def setup_logging(quiet: bool = False, verbose: bool = False) -> None:
    """Send frontex_sfm's log records to stderr as plain lines."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose else logging.INFO)
    logger = logging.getLogger(LOGGER_NAME)
    logger.setLevel(level)
    if not any(getattr(h, "_frontex", False) for h in logger.handlers):
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        handler._frontex = True  # type: ignore[attr-defined]
        logger.addHandler(handler)
    logger.propagate = False


class StageTimer:
    """Collects wall-clock seconds per named stage, in the order the stages ran."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        log.info("[%s] ...", name)
        start = time.perf_counter()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            self.seconds[name] = self.seconds.get(name, 0.0) + elapsed
            log.info("[%s] done in %.2f s", name, elapsed)
