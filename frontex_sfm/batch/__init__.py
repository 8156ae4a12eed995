"""YAML-configured batch runs: the job model, the YAML loader, the runner (local processes or Dask).

``run_batch(["street.yaml"], jobs=2)`` validates every job of every file (all problems reported
before any work), then runs them; see docs/batch.md.
"""

from .jobs import Job
from .loader import LoadedJob, load_file, load_jobs
from .runner import JobResult, job_stamp, run_batch, run_job, summary_table

__all__ = ["Job", "JobResult", "LoadedJob", "job_stamp", "load_file", "load_jobs", "run_batch", "run_job",
           "summary_table"]
