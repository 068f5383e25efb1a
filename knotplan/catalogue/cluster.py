"""Kernel builds on a Dask cluster (optional extra: ``pip install 'knotplan[cluster]'``).

Each crossing level is cut into independent tasks (:class:`~knotplan.catalogue.task.LevelTask`:
a run of the level's shadows, the subtrees of the construction tree below their parents); the
tasks read the level's arrays from, and write their part files into, the catalogue's
``PATH.partial/`` directory, so that directory must be on a file system every worker reaches.
A worker that dies takes only its running tasks with it: the scheduler runs them again
elsewhere and, as a task writes whole files under temporary names, the rerun leaves the same
bytes. The client (this process) holds the lock, makes each level's shadows and commits.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from knotplan.catalogue.task import LevelTask, Runner, run_task
from knotplan.errors import CatalogueError


def _client(scheduler: str | None, workers: int | None):
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise CatalogueError(
            "--scheduler/--workers need Dask: pip install 'knotplan[cluster]'"
        ) from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except OSError as exc:
            raise CatalogueError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    if workers is None or workers < 1:
        raise CatalogueError("--workers must be at least 1")
    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    return Client(cluster), cluster


@contextmanager
def dask_runner(scheduler: str | None = None, workers: int | None = None) -> Iterator[Runner]:
    """A runner for :func:`~knotplan.catalogue.build.build_catalogue`: the tasks of each level
    on the Dask cluster at ``scheduler`` (``tcp://HOST:PORT``), or on a local cluster of
    ``workers`` processes. Yields the runner; closes what it opened."""
    client, cluster = _client(scheduler, workers)

    def run(tasks: list[LevelTask]) -> Iterator[dict]:
        from dask.distributed import as_completed

        futures = client.map(run_task, tasks, retries=2, key=[_key(t) for t in tasks])
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()

    run.client = client  # the caller may watch or steer the cluster (tests kill a worker)
    try:
        yield run
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _key(t: LevelTask) -> str:
    return f"knotplan-level{t.n}-part{t.part}-{abs(hash(t.directory)) % 10**8}"
