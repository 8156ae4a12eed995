"""frontex run: running jobs, summary, resume, interruption, parallel processes and Dask."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from frontex_sfm.batch import run_batch, summary_table
from frontex_sfm.batch.runner import STAMP_NAME
from frontex_sfm.batch.samples import write_colmap_sample
from frontex_sfm.cli import main as cli_main
from frontex_sfm.synthetic import building_scene

REPO = Path(__file__).resolve().parents[1]
N_FACES = len(building_scene(n_views=1, width=64, height=48).faces)  # ground truth: the sample's mesh



@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("batch")
    write_colmap_sample(root / "ws_a", seed=1)
    write_colmap_sample(root / "ws_b", seed=2)
    (root / "no_photos").mkdir()  # a job reading this folder fails at run time (validation passes)
    return root


def jobs_file(folder: Path, name: str, body: str, data: Path) -> Path:
    """A job file in ``folder`` (outputs: folder/out/NAME); DATA in ``body`` stands for ``data``."""
    folder.mkdir(parents=True, exist_ok=True)
    body = body.replace("DATA", os.path.relpath(data, folder))  # relative: resolved from the file
    path = folder / name
    path.write_text("defaults:\n  output: out/{name}\n  texture: {max_page_size: 1024}\n"
                    "  export: {formats: [glb, obj]}\njobs:\n" + body)
    return path


GOOD = """\
  - {name: a, workspace: DATA/ws_a}
  - {name: b, workspace: DATA/ws_b, texture: {texel_size: 0.05}}
"""
FAILING = """\
  - name: broken
    colmap: DATA/ws_a/sparse/0
    images: DATA/no_photos
    mesh: DATA/ws_a/meshed-poisson.ply
"""


def tree_digest(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def stat_digest(folder: Path) -> dict[str, tuple]:
    return {p.relative_to(folder).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_run_summary_resume_and_failure(data: Path, tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "cfg"
    path = jobs_file(cfg, "street.yaml", GOOD + FAILING, data)
    before = {ws: (tree_digest(data / ws), stat_digest(data / ws)) for ws in ("ws_a", "ws_b")}

    code = cli_main(["run", "-q", str(path)])
    out = capsys.readouterr().out
    assert code == 1  # one job failed
    results = {r.name: r for r in run_batch(path)}  # a rerun: the good jobs are skipped, broken fails again
    assert results["a"].error is None, results["a"].traceback
    assert {n: r.status for n, r in results.items()} == {"a": "skipped", "b": "skipped", "broken": "failed"}
    assert "none of the 4 photo names" in results["broken"].error
    # the summary (of the first run) has a row per job and the error of the failed one
    lines = out.splitlines()
    assert lines[0].split() == ["job", "status", "faces", "texel", "size", "time", "output"]
    row = {line.split()[0]: line.split() for line in lines[2:5]}
    assert row["a"][1] == "done" and row["a"][2] == str(N_FACES)
    assert row["b"][1:4] == ["done", str(N_FACES), "0.05"]
    assert row["broken"][1:4] == ["failed", "-", "-"]
    assert "3 job(s): 2 done, 0 skipped, 1 failed" in out and "broken: " in out.split("errors:")[1]

    for name in ("a", "b"):
        folder = cfg / "out" / name
        files = {p.name for p in folder.iterdir()}
        assert {"model.glb", "model.obj", "model.mtl", "model_page0.png", "report.json", "log.txt",
                STAMP_NAME} <= files and "model.wrl" not in files  # formats from defaults
        assert "[atlas]" in (folder / "log.txt").read_text()
    assert not (cfg / "out" / "broken").exists()
    assert not list((cfg / "out").glob(".*"))  # no partial folder left by the failed job
    # inputs never modified (content and timestamps)
    assert before == {ws: (tree_digest(data / ws), stat_digest(data / ws)) for ws in ("ws_a", "ws_b")}

    # resume: touching one input reruns only its job; a changed option reruns its job; --force all
    glb_a = (cfg / "out" / "a" / "model.glb").read_bytes()
    photo = next((data / "ws_a" / "images").iterdir())
    st = photo.stat()
    try:
        os.utime(photo, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
        path = jobs_file(cfg, "street.yaml", GOOD, data)
        assert [(r.name, r.status) for r in run_batch(path)] == [("a", "done"), ("b", "skipped")]
    finally:
        os.utime(photo, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert (cfg / "out" / "a" / "model.glb").read_bytes() == glb_a  # same inputs: same bytes
    path = jobs_file(cfg, "street.yaml", GOOD.replace("0.05", "0.06"), data)
    assert [(r.name, r.status) for r in run_batch(path)] == [("a", "done"), ("b", "done")]  # a: mtime back
    assert [r.status for r in run_batch(path)] == ["skipped", "skipped"]
    rerun = run_batch(path, force=True)
    assert [r.status for r in rerun] == ["done", "done"] and rerun[1].texel_size == 0.06
    assert "2 job(s): 2 done" in summary_table(rerun)


def test_interrupted_job_leaves_no_output_and_rerun_completes(data: Path, tmp_path: Path) -> None:
    path = jobs_file(tmp_path, "street.yaml", GOOD, data)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "frontex_sfm", "run", "-q", str(path)], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not list(out.glob(".b.partial-*")):  # job b has started writing
            assert proc.poll() is None, "the run ended before job b could be interrupted"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert (out / "a" / STAMP_NAME).is_file()   # the finished job is complete
    assert not (out / "b").exists()             # the interrupted one left no output
    results = run_batch(path)
    assert [(r.name, r.status) for r in results] == [("a", "skipped"), ("b", "done")]
    assert (out / "b" / "model.glb").is_file() and (out / "b" / STAMP_NAME).is_file()
    assert not list(out.glob(".*"))  # the stale partial folder was removed


def test_parallel_processes_give_the_same_results(data: Path, tmp_path: Path) -> None:
    seq = jobs_file(tmp_path / "seq", "street.yaml", GOOD, data) if (tmp_path / "seq").mkdir() is None else None
    par = jobs_file(tmp_path / "par", "street.yaml", GOOD + FAILING, data) if (tmp_path / "par").mkdir() is None else None
    start = time.perf_counter()
    results = run_batch(par, jobs=2)
    parallel_s = time.perf_counter() - start
    assert [(r.name, r.status) for r in results] == [("a", "done"), ("b", "done"), ("broken", "failed")]
    run_batch(seq)
    for name in ("a", "b"):
        for f in ("model.glb", "model.obj", "model_page0.png"):
            assert (tmp_path / "par" / "out" / name / f).read_bytes() == \
                (tmp_path / "seq" / "out" / name / f).read_bytes()
    print(f"2 jobs + 1 failing in 2 processes: {parallel_s:.1f} s")


def test_a_dying_worker_fails_no_other_job(data: Path, tmp_path: Path, monkeypatch, caplog) -> None:
    """A worker process that dies (out of memory, killed) breaks the whole process pool, which
    then fails every job it still held; those jobs run again, each in a process of its own.
    The pool is replaced by one in this process whose first pool breaks after one job (killing a
    real worker can hang CPython's executor when the kill lands inside its queue operations)."""
    import logging
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from frontex_sfm.batch import runner

    pools = []

    class FakePool:
        def __init__(self, max_workers, mp_context):
            self.workers = max_workers
            pools.append(self)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def submit(self, fn, *args):
            fut = Future()
            if len(pools) == 1 and getattr(self, "ran", 0) >= 1:
                fut.set_exception(BrokenProcessPool("A process in the process pool was terminated abruptly"))
            else:
                self.ran = getattr(self, "ran", 0) + 1
                fut.set_result(fn(*args))
            return fut

    monkeypatch.setattr(runner, "ProcessPoolExecutor", FakePool)
    path = jobs_file(tmp_path, "street.yaml", GOOD + FAILING, data)
    with caplog.at_level(logging.WARNING, logger="frontex_sfm"):
        results = run_batch(path, jobs=2)
    assert "a worker process died; 2 job(s) run again" in caplog.text
    assert [p.workers for p in pools] == [2, 1, 1]
    assert [(r.name, r.status) for r in results] == [("a", "done"), ("b", "done"), ("broken", "failed")]
    assert "BrokenProcessPool" not in (results[2].error or "")


def test_dask_local_cluster(data: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    path = jobs_file(tmp_path, "street.yaml", GOOD + FAILING, data)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        results = run_batch(path, executor="dask", scheduler=cluster.scheduler_address)
    assert [(r.name, r.status) for r in results] == [("a", "done"), ("b", "done"), ("broken", "failed")]
    assert results[1].texel_size == 0.05 and results[0].faces == N_FACES
    assert (tmp_path / "out" / "a" / "model.glb").is_file()
    assert "none of the 4 photo names" in results[2].error
    assert [r.status for r in run_batch(path)] == ["skipped", "skipped", "failed"]  # resume across executors


def test_dask_missing_is_a_clear_error(data: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    path = jobs_file(tmp_path, "street.yaml", GOOD, data)
    assert cli_main(["run", str(path), "--executor", "dask"]) == 2
    assert "pip install 'frontex_sfm[dask]'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_repository_batch_example_runs(tmp_path: Path) -> None:
    """configs/batch.yaml (COLMAP workspaces, CAD + control points, survey via control points) runs
    on the shipped samples; outputs redirected to tmp_path."""
    from frontex_sfm.batch import load_jobs

    jobs = [lj.job.model_copy(update={"output": str(tmp_path / lj.job.name)})
            for lj in load_jobs([REPO / "configs" / "batch.yaml"])]
    results = run_batch(jobs)
    assert [r.status for r in results] == ["done"] * 4, summary_table(results)
    assert all(r.faces == N_FACES for r in results)
    assert (tmp_path / "cad_house" / "cameras" / "calibration.json").is_file()
    assert (tmp_path / "survey_house" / "check" / "check.json").is_file()
    # the survey mesh is in the control frame: only aligned cameras see most of it
    import json

    report = json.loads((tmp_path / "survey_house" / "report.json").read_text())
    assert report["faces_unseen"] <= 8  # of 26; the 4 bottom faces and hidden ones
