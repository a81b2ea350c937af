"""Independent jobs of the benchmark, run here or on a Dask cluster, with a progress bar.

:func:`run_jobs` runs one function over a list of jobs and returns the values in job
order. Three ways, with the same values:

- ``workers=1`` and no scheduler: one after the other in this process (the serial run),
  BLAS/OpenMP held to one thread as in the workers, so the values are the cluster's bit for bit;
- no scheduler: on a ``dask.distributed.LocalCluster`` started for the call, its workers
  one process each on 127.0.0.1 with one thread, and BLAS/OpenMP limited to one thread
  per worker (:data:`WORKER_ENV`), since the peers' small matrix products slow down
  several times when BLAS threads of two processes compete for two cores;
- ``scheduler="tcp://host:8786"``: on an existing cluster. Its workers need this
  package and its ``bench`` extra installed, and are best started with one thread
  each and the same environment (``dask worker tcp://host:8786 --nthreads 1``; the
  nanny sets the BLAS/OpenMP variables to 1 by default).

A job that raises, or whose worker dies, is recorded as a :class:`JobFailure` naming
the job's parameters; the other jobs run on. The values the jobs return travel back
to the caller, which writes every file, so workers need no shared disk.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""Environment of each local worker process, set before it starts (so before numpy loads BLAS)."""


@dataclass(frozen=True)
class JobFailure:
    """A job that did not return.

    Attributes:
        index: its place in the job list.
        label: its parameters, readable (for example ``shape=GShape sat=0.1 aoi_mm=5``).
        error: the exception's type and message.
    """

    index: int
    label: str
    error: str

    def __str__(self) -> str:
        return f"{self.label}: {self.error}"


@dataclass
class JobResults:
    """Values in job order (None where a job failed) and the failures."""

    values: list
    failures: list[JobFailure]


def default_workers() -> int:
    """Worker processes of a local cluster: the machine's cores, at most 4."""
    return max(1, min(os.cpu_count() or 1, 4))


def _describe(error: BaseException) -> str:
    return " ".join(f"{type(error).__name__}: {error}".split())


def run_jobs(
    function: Callable,
    jobs: Sequence,
    labels: Sequence[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    description: str = "jobs",
    on_result: Callable[[int, object], None] | None = None,
) -> JobResults:
    """Run ``function(job)`` for every job.

    Args:
        function: a module-level function (workers import it by name).
        jobs: its arguments, one per job (picklable).
        labels: one readable description per job, for failures.
        workers: processes of the local cluster (default :func:`default_workers`);
            1 without a scheduler runs the jobs here, one after the other.
        scheduler: address of an existing Dask scheduler, e.g. ``tcp://host:8786``.
        progress: show a tqdm bar.
        description: the bar's label.
        on_result: called here with (index, value) as each job returns, in the order
            they finish (to write its files at once).

    Raises:
        ValueError: ``labels`` and ``jobs`` differ in length, or ``workers < 1``.
        OSError: the scheduler cannot be reached.
    """
    from tqdm import tqdm  # lazy: the bench extra, loaded only when the benchmark's jobs run

    if len(labels) != len(jobs):
        raise ValueError(f"{len(jobs)} jobs but {len(labels)} labels")
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    values: list = [None] * len(jobs)
    failures: list[JobFailure] = []
    with tqdm(total=len(jobs), desc=description, disable=not progress, unit="job") as bar:
        if scheduler is None and workers == 1:
            _run_here(function, jobs, labels, values, failures, bar, on_result)
        else:
            _run_on_cluster(function, jobs, labels, workers, scheduler, values, failures, bar, on_result)
    failures.sort(key=lambda failure: failure.index)
    return JobResults(values, failures)


def _run_here(function, jobs, labels, values, failures, bar, on_result) -> None:
    """The jobs one after the other in this process, with BLAS and OpenMP held to one thread
    as in the workers: a multi-threaded product sums in another order, and the peers' values
    then differ from a cluster run's in the tenth digit."""
    from threadpoolctl import threadpool_limits  # lazy: the bench extra, loaded only when the benchmark's jobs run

    with threadpool_limits(limits=1):
        for index, job in enumerate(jobs):
            try:
                values[index] = function(job)
            except Exception as error:  # reported with its job; the others run on
                failures.append(JobFailure(index, labels[index], _describe(error)))
            else:
                if on_result is not None:
                    on_result(index, values[index])
            bar.update(1)


def _run_on_cluster(function, jobs, labels, workers, scheduler, values, failures, bar, on_result) -> None:
    # lazy: the bench extra, loaded only when the benchmark's jobs run
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=min(workers, max(len(jobs), 1)), threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address="127.0.0.1:0", env=dict(WORKER_ENV), silence_logs=logging.ERROR,
        )  # fmt: skip
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise OSError(f"cannot reach the Dask scheduler at {scheduler}: {error}") from error
    try:
        futures = client.map(function, list(jobs), pure=False)
        where = {future.key: index for index, future in enumerate(futures)}
        for future in as_completed(futures):
            index = where[future.key]
            if future.status == "finished":
                values[index] = future.result()
                if on_result is not None:
                    on_result(index, values[index])
            else:  # an error, or a worker that died (KilledWorker), or a cancelled job
                try:
                    error = future.exception()
                except BaseException as cancelled:  # noqa: BLE001 - a cancelled future raises here
                    error = cancelled
                failures.append(JobFailure(index, labels[index], _describe(error)))
            future.release()
            bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
