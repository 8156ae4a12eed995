"""Running jobs: one job (:func:`run_job`), a batch (:func:`run_batch`), the summary table.

Safety. A job writes everything (model files, atlas pages, report.json, log.txt, the calibrate
output ``cameras/``, the check report ``check/``) into a hidden temporary folder beside its output
folder (``.NAME.partial-XXXX``) and, when all is written, renames it into place (the old output, if
any, is first renamed aside and then deleted). So an interrupted job leaves no output at all (a
stale partial folder is removed by the next run) and a finished one is complete. Inputs are only
read. An output folder that exists but was not written by ``frontex run`` is never replaced.

Resume. The last file written, ``OUTPUT/frontex_job.json``, holds a SHA-256 stamp of the job's
options and of its inputs' *sizes and modification times* (not their content: for folders of
thousands of photos, hashing every byte on each run would cost more than it saves). A job whose
stamp is unchanged is skipped unless ``force``; touching or replacing an input, or changing an
option, runs it again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Literal, Sequence, Union

from ..errors import FrontexError
from ..files import make_temp_dir
from ..progress import LOGGER_NAME, log
from .jobs import Job
from .loader import LoadedJob, job_input_problems, load_jobs, validate_jobs

STAMP_NAME = "frontex_job.json"
LOG_NAME = "log.txt"
STAMP_VERSION = 1


@dataclass
class JobResult:
    """What became of one job.

    Attributes:
        name: the job's name. status: "done", "skipped" (unchanged since its last run) or "failed".
        output: the job's output folder (absolute).
        faces: faces of the mesh; texel_size: scene units per texel (None when failed).
        seconds: wall-clock time of this run of the job.
        error: the error message of a failed job; traceback: for unexpected errors (bugs).
        files: the files written, relative to ``output``.
    """

    name: str
    status: Literal["done", "skipped", "failed"]
    output: Path
    faces: int | None = None
    texel_size: float | None = None
    seconds: float = 0.0
    error: str | None = None
    traceback: str | None = None
    files: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status != "failed"


# ----------------------------------------------------------------------------------------------
# Stamp


def _file_entries(path: Path) -> list[list]:
    """[relative name, size, mtime_ns] of a file, or of every file below a folder (sorted)."""
    if path.is_file():
        st = path.stat()
        return [[path.name, st.st_size, st.st_mtime_ns]]
    entries = []
    for root, dirs, files in os.walk(path):
        dirs.sort()
        for name in sorted(files):
            p = Path(root) / name
            st = p.stat()
            entries.append([p.relative_to(path).as_posix(), st.st_size, st.st_mtime_ns])
    return entries


def _input_parts(job: Job) -> dict[str, Path]:
    """The input files and folders the job reads (a workspace: only the parts found in it)."""
    parts = {k: Path(v) for k, v in job.input_paths().items()}
    if job.workspace is not None:
        from ..commands.colmap import find_layout

        found = find_layout(Path(job.workspace), job.layout, None, None, str(job.mesh) if job.mesh else None)
        del parts["workspace"]
        parts.update(colmap=found.sparse, images=found.images, mesh=found.mesh)
    return parts


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("frontex_sfm")
    except PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown"


def job_stamp(job: Job) -> str:
    """SHA-256 of the job's options and its inputs' names, sizes and modification times."""
    data = {
        "stamp_version": STAMP_VERSION,
        "frontex_version": _version(),
        "job": job.model_dump(mode="json"),
        "inputs": {k: [str(p), _file_entries(p)] for k, p in sorted(_input_parts(job).items())},
    }
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _read_stamp(out: Path) -> dict | None:
    try:
        data = json.loads((out / STAMP_NAME).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _current(out: Path, stamp: str) -> dict | None:
    """The stored stamp of ``out`` when it matches ``stamp`` and every file it lists is there."""
    previous = _read_stamp(out)
    if previous and previous.get("stamp") == stamp and all((out / f).exists() for f in previous.get("files", [])):
        return previous
    return None


def is_up_to_date(job: Job) -> bool:
    """True when the job's output holds a finished run with the same inputs and options."""
    return _current(Path(job.output), job_stamp(job)) is not None


# ----------------------------------------------------------------------------------------------
# One job


class _Forward(logging.Handler):
    """Passes records at or above ``level`` on to the parent logger's handlers (what
    propagation did before the job's log lowered the logger's level)."""

    def __init__(self, logger: logging.Logger, level: int):
        super().__init__(level)
        self._parent = logger.parent

    def emit(self, record: logging.LogRecord) -> None:
        if self._parent is not None:
            self._parent.handle(record)


@contextmanager
def _job_log(path: Path, name: str, worker: bool) -> Iterator[None]:
    """Write the job's full log (INFO and up) to ``path``; console output stays as it was
    configured, with lines prefixed by the job name (a worker process: warnings only)."""
    logger = logging.getLogger(LOGGER_NAME)
    prefix = logging.Formatter(f"[{name}] %(message)s")
    console_level = max(logging.WARNING, logger.getEffectiveLevel()) if worker else logger.getEffectiveLevel()
    saved_level, saved_propagate = logger.level, logger.propagate
    consoles = [h for h in logger.handlers if getattr(h, "_frontex", False)]
    saved = [(h, h.formatter, h.level) for h in consoles]
    extra: list[logging.Handler] = []
    if worker and not consoles:
        console = logging.StreamHandler(sys.stderr)
        console.setFormatter(prefix)
        consoles = [console]
        extra.append(console)
    elif logger.propagate:
        extra.append(_Forward(logger, console_level))
    for h in consoles:
        h.setFormatter(prefix)
        h.setLevel(max(h.level, console_level))
    file_handler = logging.FileHandler(path, encoding="utf-8")
    file_handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    extra.append(file_handler)
    logger.setLevel(min(logger.getEffectiveLevel(), logging.INFO))
    logger.propagate = False
    for h in extra:
        logger.addHandler(h)
    try:
        yield
    finally:
        for h in extra:
            logger.removeHandler(h)
            h.close()
        for h, fmt, level in saved:
            h.setFormatter(fmt)
            h.setLevel(level)
        logger.setLevel(saved_level)
        logger.propagate = saved_propagate


def _remove_stale(out: Path) -> None:
    """Remove partial/old folders an interrupted earlier run of this job left beside ``out``."""
    for pattern in (f".{out.name}.partial-*", f".{out.name}.old-*"):
        for p in out.parent.glob(pattern):
            log.info("removing %s (left by an interrupted run)", p)
            shutil.rmtree(p, ignore_errors=True)


def _swap_into_place(tmp: Path, out: Path) -> None:
    """Rename the finished ``tmp`` to ``out``; an existing ``out`` is renamed aside, then deleted."""
    old = None
    if out.exists():
        old = make_temp_dir(out.parent, f".{out.name}.old-")
        os.replace(out, old)  # onto the empty folder mkdtemp made: atomic on POSIX
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _load_scene(job: Job, work: Path):
    """The Scene of the job: its cameras (calibrated into work/cameras first for
    correspondences), checked and aligned against control points when it has them."""
    from ..pipeline import load_scene

    kwargs: dict = {"strict": job.texture.strict, "allow_photos_outside": job.texture.allow_photos_outside}
    if job.workspace is not None:
        from ..commands.colmap import find_layout

        found = find_layout(Path(job.workspace), job.layout, None, None, str(job.mesh) if job.mesh else None)
        log.info("COLMAP workspace %s (%s layout): model %s, photos %s, mesh %s",
                 job.workspace, found.layout, found.sparse, found.images, found.mesh)
        kwargs.update(mesh=found.mesh, colmap=found.sparse, images=found.images)
    elif job.colmap is not None:
        kwargs.update(mesh=job.mesh, colmap=job.colmap, images=job.images)
    elif job.cameras is not None:
        kwargs.update(mesh=job.mesh, cameras=job.cameras, images=job.images)
    else:
        from ..calibration import calibrate

        result = calibrate(job.correspondences, job.calibrate, output_dir=work / "cameras")
        for line in result.table().splitlines():
            log.info("%s", line)
        kwargs.update(mesh=job.mesh, cameras=work / "cameras", images=job.images)

    if job.control is None:
        return load_scene(**kwargs)
    # load_scene checks the cameras against the control points (dropping failed photos, or
    # stopping, per job.check.on_failed) and aligns them when job.check.align_to_control.
    scene = load_scene(**kwargs, control=job.control, check_options=job.check)
    report = scene.notes.get("check")
    if report is not None:
        report.write(work / "check")  # check.json + report.html beside the model
    return scene
    # Until load_scene takes control points itself: check, then drop/align the views here.
    from ..check import apply_to_views, check

    scene = load_scene(**kwargs)
    model = kwargs.get("colmap") or kwargs.get("cameras")
    result = check(model, job.control, job.check, output_dir=work / "check")
    scene.views = apply_to_views(scene.views, result, align=job.check.align_to_control,
                                 on_failed=job.check.on_failed)
    return scene


def _execute(job: Job, work: Path) -> dict:
    from ..pipeline import summary_lines, texture, write_outputs

    scene = _load_scene(job, work)
    mesh = texture(scene, job.texture)
    write_outputs(mesh, work, job.export, basename=job.basename, overwrite=True)  # work: our own new folder
    for line in summary_lines(mesh.report):
        log.info(line)
    return mesh.report


def run_job(job: Job, force: bool = False, worker: bool = False) -> JobResult:
    """Run one job (paths absolute, name set: see :meth:`Job.resolved`); never raises for a
    failing job: the error is in the result. KeyboardInterrupt still stops it (leaving no output).

    Args:
        force: run even when the output is up to date.
        worker: running in a worker process (parallel or Dask): the console shows only the
            job's warnings, prefixed by its name; the full log is in OUTPUT/log.txt either way.
    """
    start = time.perf_counter()
    out = Path(job.output)
    tmp: Path | None = None
    try:
        if out.parent.is_dir():
            _remove_stale(out)  # also when the job is then skipped (docs/batch.md)
        stamp = job_stamp(job)
        previous = _current(out, stamp)
        if not force and previous is not None:
            return JobResult(job.name, "skipped", out, previous.get("faces"), previous.get("texel_size"),
                             time.perf_counter() - start, files=previous.get("files", []))
        if out.exists() and _read_stamp(out) is None and any(out.iterdir()):
            raise FrontexError(f"output {out} exists and was not written by frontex run; it is not "
                               "replaced. Choose another output folder or empty it.")
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = make_temp_dir(out.parent, f".{out.name}.partial-")  # the umask's mode, not 0700
        with _job_log(tmp / LOG_NAME, job.name, worker):
            report = _execute(job, tmp)
        files = sorted(p.relative_to(tmp).as_posix() for p in tmp.rglob("*") if p.is_file())
        result = JobResult(job.name, "done", out, report.get("faces"), report.get("texel_size"),
                           files=files + [STAMP_NAME])
        from ..pipeline import write_json_atomic

        write_json_atomic(tmp / STAMP_NAME, {
            "stamp": stamp, "name": job.name, "status": "done", "faces": result.faces,
            "texel_size": result.texel_size, "seconds": round(time.perf_counter() - start, 3),
            "files": result.files, "job": job.model_dump(mode="json")})
        _swap_into_place(tmp, out)
        tmp = None
        result.seconds = time.perf_counter() - start
        return result
    except FrontexError as exc:
        return JobResult(job.name, "failed", out, seconds=time.perf_counter() - start, error=str(exc))
    except Exception as exc:  # a bug or an unreadable file: reported, the other jobs go on
        return JobResult(job.name, "failed", out, seconds=time.perf_counter() - start,
                         error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc())
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


# ----------------------------------------------------------------------------------------------
# A batch

Source = Union[str, os.PathLike, Job, dict]


def collect_jobs(sources: Source | Iterable[Source]) -> list[LoadedJob]:
    """YAML files, Job objects or job dicts -> validated jobs (relative paths of Job objects and
    dicts: from the working directory). Raises FrontexError listing every problem."""
    if isinstance(sources, (str, os.PathLike, Job, dict)):
        sources = [sources]
    loaded: list[LoadedJob] = []
    problems: list[str] = []
    for i, src in enumerate(sources):
        if isinstance(src, (str, os.PathLike)):
            try:
                loaded += load_jobs([src])
            except FrontexError as exc:
                problems.append(str(exc))
            continue
        try:
            job = src if isinstance(src, Job) else Job.model_validate(src)
        except Exception as exc:
            problems.append(f"job {i}: {exc}")
            continue
        job = job.resolved(Path.cwd())
        problems += [f"job {job.name}{p}" for p in job_input_problems(job, job.name)]
        loaded.append(LoadedJob(job, None, ""))
    if problems:
        raise FrontexError("\n".join(problems))
    validate_jobs(loaded)
    return loaded


def _progress_line(i: int, n: int, r: JobResult) -> str:
    if r.status == "failed":
        return f"[{i}/{n}] {r.name}: FAILED after {r.seconds:.1f} s: {r.error.splitlines()[0]}"
    if r.status == "skipped":
        return f"[{i}/{n}] {r.name}: skipped (unchanged since its last run; --force runs it again)"
    return (f"[{i}/{n}] {r.name}: done in {r.seconds:.1f} s ({r.faces} faces, texel size "
            f"{r.texel_size:.4g}) -> {r.output}")


def run_batch(sources: Source | Sequence[Source], jobs: int = 1, force: bool = False,
              executor: Literal["local", "dask"] = "local", scheduler: str | None = None,
              on_result: Callable[[JobResult], None] | None = None) -> list[JobResult]:
    """Validate every job, then run them; one failing job does not stop the others.

    Args:
        sources: YAML file paths, :class:`Job` objects or job dicts (or one of them).
        jobs: local executor: number of parallel processes (1: in this process). Dask without a
            scheduler: number of workers of the LocalCluster started for the run.
        force: run jobs whose output is up to date, too.
        executor: "local" or "dask" (needs ``pip install 'frontex_sfm[dask]'``).
        scheduler: Dask scheduler address (``tcp://host:8786``); None starts a LocalCluster.
        on_result: called with each JobResult as it finishes (progress).

    Returns:
        One JobResult per job, in the order of the jobs.

    Raises:
        FrontexError: a configuration problem (nothing is run then).
    """
    if jobs < 1:
        raise FrontexError(f"--jobs must be at least 1, got {jobs}.")
    if executor not in ("local", "dask"):
        raise FrontexError(f"executor must be 'local' or 'dask', got {executor!r}.")
    job_list = [lj.job for lj in collect_jobs(sources)]
    n = len(job_list)
    results: list[JobResult | None] = [None] * n
    done = 0

    def finished(index: int, result: JobResult) -> None:
        nonlocal done
        done += 1
        results[index] = result
        log.log(logging.ERROR if result.status == "failed" else logging.INFO,
                "%s", _progress_line(done, n, result))
        if result.traceback:
            log.debug("%s", result.traceback)
        if on_result is not None:
            on_result(result)

    if executor == "dask":
        _run_dask(job_list, force, scheduler, jobs, finished)
    elif jobs == 1 or n == 1:
        for i, job in enumerate(job_list):
            log.info("[%d/%d] %s: running -> %s", i + 1, n, job.name, job.output)
            finished(i, run_job(job, force))
    else:
        _run_processes(job_list, force, jobs, finished)
    return [r for r in results if r is not None]


def _failed(job: Job, exc: BaseException) -> JobResult:
    return JobResult(job.name, "failed", Path(job.output), error=f"{type(exc).__name__}: {exc}")


def _run_processes(job_list: list[Job], force: bool, workers: int, finished) -> None:
    import multiprocessing

    # spawn, not fork: the parent may hold threads (BLAS, Embree) that a fork would copy mid-state.
    workers = min(workers, len(job_list))
    log.info("running %d jobs in %d processes (each job's full log: OUTPUT/%s)", len(job_list), workers, LOG_NAME)
    ctx = multiprocessing.get_context("spawn")
    broken: list[int] = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_job, job, force, True): i for i, job in enumerate(job_list)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                result = fut.result()
            except BrokenProcessPool:
                # One worker died (out of memory, killed): the pool fails every job it still held,
                # though only one of them was the cause.
                broken.append(i)
                continue
            except Exception as exc:
                result = _failed(job_list[i], exc)
            finished(i, result)
    if broken:
        log.warning("a worker process died; %d job(s) run again, each in a process of its own", len(broken))
    for i in sorted(broken):  # a job that kills its process again now fails alone
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
            try:
                result = pool.submit(run_job, job_list[i], force, True).result()
            except Exception as exc:  # its worker process died (e.g. out of memory)
                result = _failed(job_list[i], exc)
        finished(i, result)


def _run_dask(job_list: list[Job], force: bool, scheduler: str | None, workers: int, finished) -> None:
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError:
        raise FrontexError("--executor dask needs the dask and distributed packages: "
                           "pip install 'frontex_sfm[dask]' (on the workers too).") from None
    cluster = None
    try:
        if scheduler:
            client = Client(scheduler, timeout="20s")
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
    except (OSError, TimeoutError) as exc:
        raise FrontexError(f"cannot reach the Dask scheduler at {scheduler}: {exc}. Is it running "
                           "(dask scheduler), and is the address tcp://HOST:PORT?") from None
    try:
        log.info("running %d jobs on the Dask cluster %s (%d workers)", len(job_list),
                 scheduler or "LocalCluster", len(client.scheduler_info().get("workers", {})))
        futures = {client.submit(run_job, job, force, True, pure=False,
                                 key=f"frontex-{job.name}-{os.urandom(4).hex()}"): i
                   for i, job in enumerate(job_list)}
        for fut in dask_completed(list(futures)):
            i = futures[fut]
            try:
                result = fut.result()
            except Exception as exc:  # e.g. KilledWorker, or frontex_sfm missing on a worker
                result = _failed(job_list[i], exc)
            finished(i, result)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ----------------------------------------------------------------------------------------------
# Summary


def _short(path: Path) -> str:
    """``path`` relative to the working directory when inside it, else absolute."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def summary_table(results: Sequence[JobResult]) -> str:
    """Job, status, faces, texel size, time, output; then the errors of failed jobs."""
    header = ("job", "status", "faces", "texel size", "time", "output")
    rows = [(r.name, r.status, "-" if r.faces is None else str(r.faces),
             "-" if r.texel_size is None else f"{r.texel_size:.4g}", f"{r.seconds:.1f} s",
             _short(r.output)) for r in results]
    widths = [max(len(h), *(len(row[k]) for row in rows)) if rows else len(h) for k, h in enumerate(header)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(header, widths)).rstrip(),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    counts = {s: sum(r.status == s for r in results) for s in ("done", "skipped", "failed")}
    lines.append(f"{len(results)} job(s): {counts['done']} done, {counts['skipped']} skipped, "
                 f"{counts['failed']} failed")
    failed = [r for r in results if r.status == "failed"]
    if failed:
        lines.append("errors:")
        for r in failed:
            text = r.error.replace("\n", "\n    ")
            lines.append(f"  {r.name}: {text}")
    return "\n".join(lines)
