"""``frontex run FILE.yaml [FILE.yaml ...]``: run YAML-configured jobs (see docs/batch.md).

Every job of every file is validated first (all problems at once, exit status 2, nothing run);
then the jobs run, each into its own output folder; a failing job does not stop the others.
A summary table ends the run; exit status 1 when a job failed, else 0.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE.yaml", help="job files (one job, or defaults + jobs)")
    parser.add_argument("-j", "--jobs", type=int, default=1, metavar="N",
                        help="run N jobs at a time in separate processes (local executor), or the "
                             "number of workers of the local Dask cluster (dask without --scheduler); "
                             "default 1")
    parser.add_argument("--force", action="store_true",
                        help="run every job, also those whose inputs and options are unchanged "
                             "since their last successful run")
    parser.add_argument("--executor", choices=["local", "dask"], default="local",
                        help="local: this machine's processes; dask: a Dask distributed cluster "
                             "(needs pip install 'frontex_sfm[dask]')")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="with --executor dask: the scheduler address, e.g. tcp://10.0.0.5:8786 "
                             "(default: start a local cluster)")
    parser.add_argument("--dry-run", action="store_true",
                        help="validate the files and list the jobs with what would happen, run nothing")


def main(args: argparse.Namespace) -> int:
    from ..batch.loader import load_jobs
    from ..batch.runner import is_up_to_date, run_batch, summary_table
    from ..errors import FrontexError

    if args.scheduler and args.executor != "dask":
        raise FrontexError("--scheduler is for --executor dask.")
    if args.dry_run:
        loaded = load_jobs(args.files)
        for lj in loaded:
            state = "up to date (skipped)" if is_up_to_date(lj.job) and not args.force else "would run"
            print(f"{lj.job.name}: {lj.job.source} -> {lj.job.output}: {state}")
        return 0
    results = run_batch(args.files, jobs=args.jobs, force=args.force, executor=args.executor,
                        scheduler=args.scheduler)
    print(summary_table(results))
    return 1 if any(r.status == "failed" for r in results) else 0
