"""Writing a catalogue: Parquet part files in ``PATH.partial/``, then one commit.

Every file is written whole under a temporary name and renamed, so a task that is run again
(a Dask retry after a worker died) simply replaces its own part. :class:`CatalogueWriter`
holds the one-writer lock from construction to :meth:`~CatalogueWriter.commit` or
:meth:`~CatalogueWriter.abort`.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from knotplan.catalogue.store import (
    APPLICATION,
    MANIFEST,
    ROW_GROUP,
    SCHEMA_VERSION,
    BuildSettings,
    acquire_lock,
    partial_path,
    previous_path,
    recover,
    remove_path,
)

SCHEMAS = {
    "shadows": pa.schema(
        [
            ("id", pa.int64()),
            ("crossings", pa.int8()),
            ("word", pa.binary()),  # crossing (0-based) per passage, one byte each
            ("eps", pa.binary()),  # 1 for eps = +1, 0 for -1, one byte per crossing
            ("outer", pa.int16()),  # smallest dart of the outer face, -1 on the sphere
            ("i_outer", pa.bool_()),
            ("t_outer", pa.bool_()),
            ("kinks", pa.int8()),  # crossings whose two passages are consecutive
            ("first_state", pa.int64()),
            ("states", pa.int32()),
        ]
    ),
    "states": pa.schema(
        [
            ("id", pa.int64()),
            ("shadow", pa.int64()),
            ("mask", pa.int32()),  # bit c: crossing c's first passage is over
            ("cost", pa.float64()),  # inf where unreachable
            ("pred", pa.int64()),  # -1 for the straight string
            ("move", pa.int32()),  # index into the manifest's moves, -1 for none
            ("knot", pa.int16()),  # index into the manifest's knots, -1 where not closable
        ]
    ),
    # the construction tree: shadow ``id``'s C_I+ children are ids first_child, first_child + 1...
    "tree": pa.schema([("id", pa.int64()), ("first_child", pa.int64())]),
    "edges": pa.schema(
        [("id", pa.int64()), ("src", pa.int64()), ("dst", pa.int64()), ("move", pa.int32())]
    ),
}


#: Low-cardinality columns, dictionary-encoded (the others compress better plain).
DICTIONARY = {
    "shadows": ["crossings", "outer", "kinks", "states"],
    "states": ["mask", "cost", "move", "knot"],
    "edges": ["move"],
    "tree": [],
}


def part_name(kind: str, crossings: int | None = None, part: int = 0) -> str:
    """``states-05-00003.parquet``; ``edges-00000.parquet`` for edges."""
    level = "" if crossings is None else f"{crossings:02d}-"
    return f"{kind}-{level}{part:05d}.parquet"


def write_part(directory: str | Path, name: str, kind: str, columns: dict) -> dict:
    """Write one whole Parquet file (temporary name, then rename); its manifest entry."""
    table = pa.Table.from_pydict(columns, schema=SCHEMAS[kind])
    d = Path(directory)
    tmp = d / f".{name}.{os.getpid()}.tmp"
    pq.write_table(
        table,
        tmp,
        compression="zstd",
        use_dictionary=DICTIONARY[kind],
        row_group_size=ROW_GROUP,
        write_statistics=["id", "crossings", "knot", "shadow"],
    )
    os.replace(tmp, d / name)
    first = int(table["id"][0].as_py()) if table.num_rows else 0
    return {"rows": table.num_rows, "first_id": first, "bytes": (d / name).stat().st_size}


class CatalogueWriter:
    """Collects part files in ``PATH.partial/``; :meth:`commit` renames it onto ``PATH``."""

    def __init__(self, path: str | Path, settings: BuildSettings) -> None:
        self.path = Path(path)
        self.lock = acquire_lock(self.path)
        try:
            recover(self.path)
            self.tmp = partial_path(self.path)
            remove_path(self.tmp)
            self.tmp.mkdir(parents=True)
        except BaseException:
            self.lock.unlink(missing_ok=True)
            raise
        self.settings = settings
        self.started = time.time()
        self.files: dict[str, dict] = {}

    def add(self, name: str, kind: str, columns: dict) -> None:
        """Write a part file now (``kind``: shadows, states or edges)."""
        self.register(name, write_part(self.tmp, name, kind, columns))

    def register(self, name: str, info: dict) -> None:
        """Record a part file someone else (a worker) wrote into :attr:`tmp`."""
        if info["rows"]:
            self.files[name] = info
        else:
            (self.tmp / name).unlink(missing_ok=True)

    def commit(self, info: dict) -> Path:
        """Write the manifest (``info``: builder, moves, knots, stats, summary) and move the
        directory into place: the old catalogue is renamed aside, the new one onto ``PATH``,
        the old one deleted."""
        for stray in self.tmp.iterdir():
            if stray.name not in self.files:
                remove_path(stray)
        manifest = {
            "application": APPLICATION,
            "schema_version": SCHEMA_VERSION,
            "settings": self.settings.as_json(),
            "built_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "build_seconds": round(time.time() - self.started, 3),
            "row_group": ROW_GROUP,
            "files": self.files,
            **info,
        }
        (self.tmp / MANIFEST).write_text(json.dumps(manifest), encoding="utf-8")
        prev = previous_path(self.path)
        if self.path.exists() or self.path.is_symlink():
            os.rename(self.path, prev)
        os.rename(self.tmp, self.path)
        remove_path(prev)
        self.lock.unlink(missing_ok=True)
        return self.path

    def abort(self) -> None:
        """Drop the partial directory; the previous catalogue stays as it was."""
        remove_path(self.tmp)
        self.lock.unlink(missing_ok=True)
