"""Kernel builds on a real local Dask cluster: a killed worker costs a rerun, not the result."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from knotplan.catalogue.build import build_catalogue
from knotplan.catalogue.cluster import dask_runner
from knotplan.catalogue.store import BuildSettings, open_catalogue


def content(path: Path) -> tuple:
    """Everything a catalogue holds, independent of how it was cut into part files."""
    manifest = json.loads((path / "catalogue.json").read_text())
    tables = []
    for kind in ("shadows", "states"):
        parts = [pq.read_table(path / n) for n in sorted(manifest["files"]) if n.startswith(kind)]
        tables.append(pa.concat_tables(parts).sort_by("id"))
    keep = ("settings", "moves", "knots", "stats")
    return tuple(tables), {k: manifest[k] for k in keep}


@pytest.mark.slow
def test_local_cluster_with_a_killed_worker_builds_the_same_catalogue(tmp_path):
    single = tmp_path / "single.catalogue"
    build_catalogue(BuildSettings(5), single)
    spread = tmp_path / "spread.catalogue"
    killed = []
    with dask_runner(workers=2) as run:
        pids = sorted(run.client.run(os.getpid).values())

        def runner(tasks):
            for i, result in enumerate(run(tasks)):
                if tasks[0].n == 5 and i == 3 and not killed:
                    os.kill(pids[0], signal.SIGKILL)  # mid-level: the worker had tasks queued
                    killed.append(pids[0])
                yield result

        build_catalogue(BuildSettings(5), spread, runner=runner, chunk_states=1 << 12)
    assert killed
    assert content(spread) == content(single)
    assert open_catalogue(spread).total == 823905
