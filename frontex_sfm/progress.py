"""Logging set-up, progress of long loops, and per-stage timing and memory.

All progress goes through the ``frontex_sfm`` logger; ``--quiet`` raises its level to WARNING.
Long loops (photos, pages, chunks) report through :func:`progress` / :class:`Progress`: a bar
(tqdm) on a terminal, one log line per item elsewhere (logs, pipes, tests).
"""

from __future__ import annotations

import logging
import os
import resource
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator, TypeVar

T = TypeVar("T")

LOGGER_NAME = "frontex_sfm"
log = logging.getLogger(LOGGER_NAME)


def setup_logging(quiet: bool = False, verbose: bool = False) -> None:
    """Send frontex_sfm's log records to stderr as plain lines."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose else logging.INFO)
    logger = logging.getLogger(LOGGER_NAME)
    logger.setLevel(level)
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)
    logger.propagate = False


def reset_logging() -> None:
    """Undo setup_logging (for embedding and tests): no frontex handler, records propagate."""
    logger = logging.getLogger(LOGGER_NAME)
    for handler in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(handler)
    logger.setLevel(logging.NOTSET)
    logger.propagate = True


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever sys.stderr is at the time of the record (not the one at set-up), so
    a test harness or a caller that swaps sys.stderr never gets writes to a closed stream.
    While a progress bar is on screen, records are written above it (tqdm.write)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        if _BARS:
            try:
                from tqdm import tqdm

                tqdm.write(self.format(record), file=sys.stderr)
                return
            except Exception:  # pragma: no cover - fall back to a plain line
                pass
        super().emit(record)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


# ----------------------------------------------------------------------------------------------
# Progress of long loops

_BARS: list = []  # the tqdm bars on screen (log records go above them)
#: Non-terminal output logs every item of loops up to this long, else every tenth of the way.
LOG_EVERY_ITEM_UP_TO = 100


def _bar_wanted() -> bool:
    """A bar only on a terminal, at the default level (-q silences it, -v gets plain lines),
    and only where setup_logging put frontex's own handler (the CLI; not a library caller)."""
    logger = logging.getLogger(LOGGER_NAME)
    if logger.getEffectiveLevel() != logging.INFO:
        return False
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """Progress of a loop of ``total`` items of one kind (photos, pages, chunks).

    Use it as a context manager and call :meth:`step` once per item done. On a terminal (stderr
    a TTY, default verbosity, CLI logging set up) it draws a tqdm bar that disappears when the
    loop ends; ``-q`` and ``-v`` and every non-terminal output get log lines instead: the
    message given to :meth:`step`, or ``"  <what> i/n"``, for every item of loops up to
    LOG_EVERY_ITEM_UP_TO items and every tenth of the way for longer ones. Messages are logged at
    INFO, so ``--quiet`` silences them like all progress.

    The stages' per-item lines move to it as they are::

        # before: log.info("  depth map %d/%d: %s", i + 1, len(views), view.name)
        with Progress(len(views), "depth maps") as bar:
            for i, view in enumerate(views):
                ...
                bar.step("  depth map %d/%d: %s", i + 1, len(views), view.name)

    The same text is logged as before when there is no bar, so log files and tests keep their
    lines. An item that does nothing is still stepped (``bar.step("photo %d/%d %s: nothing to
    paint", ...)``), so the count reaches its total. :meth:`step` may be called from worker
    threads (thread_map results are usually stepped in the caller's loop).
    """

    def __init__(self, total: int, what: str, unit: str | None = None) -> None:
        """``total`` items; ``what``: plural noun ("depth maps"); ``unit``: singular ("photo")."""
        self.total = int(total)
        self.what = what
        self.done = 0
        self._lock = threading.Lock()
        self._bar = None
        if self.total > 1 and _bar_wanted():
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=f"  {what}", unit=" " + (unit or "item"),
                             file=sys.stderr, leave=False, dynamic_ncols=True, mininterval=0.2)
            _BARS.append(self._bar)
        self._log_every = 1 if self.total <= LOG_EVERY_ITEM_UP_TO else max(1, self.total // 10)

    def step(self, message: str | None = None, *args, n: int = 1) -> None:
        """One item (or ``n``) done; ``message % args`` is the log line without a bar."""
        with self._lock:
            self.done += n
            done = self.done
        if self._bar is not None:
            self._bar.update(n)
            return
        if done % self._log_every and done != self.total:
            return
        if message is None:
            log.info("  %s %d/%d", self.what, done, self.total)
        else:
            log.info(message, *args)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            if self._bar in _BARS:
                _BARS.remove(self._bar)
            self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def progress(items: Iterable[T], total: int | None = None, what: str = "items",
             describe: Callable[[T], str] | None = None, unit: str | None = None) -> Iterator[T]:
    """Yield ``items`` and report each one as done when the next is asked for (see Progress).

    Args:
        items: anything iterable (a list, a generator, ``thread_map(...)``'s results).
        total: number of items (default ``len(items)``).
        what: plural noun for the bar and the lines ("photos rendered").
        describe: optional ``item -> str`` for the log line ``"  <what> i/n: <describe(item)>"``.
        unit: singular noun of the bar's rate ("photo": "2.1 s/photo").

    Example::

        for image in progress(thread_map(render, views), len(views), "photos rendered"):
            ...
    """
    if total is None:
        total = len(items)  # type: ignore[arg-type]
    with Progress(total, what, unit) as bar:
        for i, item in enumerate(items):
            yield item
            if describe is None:
                bar.step()
            else:
                bar.step("  %s %d/%d: %s", what, i + 1, total, describe(item))


# ----------------------------------------------------------------------------------------------
# Stages: time and memory


def rss_bytes() -> int:
    """The process's resident memory now, bytes (0 where /proc is missing)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def peak_rss_bytes() -> int:
    """The process's peak resident memory so far (ru_maxrss), bytes."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(peak) * (1 if sys.platform == "darwin" else 1024)


class _MemorySampler:
    """Highest resident memory seen during a stage: the process peak when the stage raised it
    (exact), else the highest of samples taken every ``interval`` seconds (close)."""

    def __init__(self, interval: float = 0.02) -> None:
        self.interval = interval
        self.start_peak = peak_rss_bytes()
        self.highest = rss_bytes()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="frontex-memory", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.highest = max(self.highest, rss_bytes())

    def stop(self) -> int:
        self._stop.set()
        self._thread.join()
        peak = peak_rss_bytes()
        return peak if peak > self.start_peak else max(self.highest, rss_bytes())


class StageTimer:
    """Collects wall-clock seconds and peak resident memory per named stage, in run order.

    Attributes:
        seconds: stage name -> seconds (summed when a stage name repeats).
        peak_bytes: stage name -> the highest resident memory of the process during the stage.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.peak_bytes: dict[str, int] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        log.info("[%s] ...", name)
        start = time.perf_counter()
        sampler = _MemorySampler()
        try:
            yield
        finally:
            elapsed = time.perf_counter() - start
            peak = sampler.stop()
            self.seconds[name] = self.seconds.get(name, 0.0) + elapsed
            self.peak_bytes[name] = max(self.peak_bytes.get(name, 0), peak)
            log.info("[%s] done in %.2f s", name, elapsed)
