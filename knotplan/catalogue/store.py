"""The state catalogue on disk: a directory of Parquet files with a JSON manifest.

A catalogue stores only what cannot be derived cheaply. Per shadow (a diagram without
over/under): its passage word, local orientations and outer face, and where its states start.
Per state: its shadow and over/under mask, the minimum cost from the straight string, the
predecessor on a cheapest plan with the move id, and the closure knot type. Codes, P-data, Face
Lists and endpoint faces are derived on read (:func:`state_record`). The layout, the
interruption behaviour and the one-writer lock are documented in ``docs/catalogue.md``.

Writing: :class:`CatalogueWriter` (used by :mod:`knotplan.catalogue.build`). Reading:
:func:`open_catalogue` returns a :class:`Catalogue`; :mod:`knotplan.catalogue.read` answers
stats, queries, plans and exports. Nothing touches the disk at import.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from knotplan.core.canonical import ENDS, SURFACES
from knotplan.core.moves import ALL_KINDS, PAPER_MOVES
from knotplan.errors import CatalogueError
from knotplan.planning.costs import CostModel, load_costs

SCHEMA_VERSION = 2
APPLICATION = "knotplan-catalogue"
ENV_VAR = "KNOTPLAN_CATALOG"
DEFAULT_FILE = "knotplan.catalogue"
MANIFEST = "catalogue.json"
ROW_GROUP = 1 << 16  # rows per Parquet row group: a point lookup reads one group

SHADOW_SCHEMA = pa.schema(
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
)
STATE_SCHEMA = pa.schema(
    [
        ("id", pa.int64()),
        ("shadow", pa.int64()),
        ("mask", pa.int32()),  # bit c: crossing c's first passage is over
        ("cost", pa.float64()),
        ("pred", pa.int64()),
        ("move", pa.int32()),  # index into the manifest's moves
        ("knot", pa.int16()),  # index into the manifest's knots
    ]
)
EDGE_SCHEMA = pa.schema([("src", pa.int64()), ("dst", pa.int64()), ("move", pa.int32())])


@dataclass(frozen=True)
class BuildSettings:
    """What a catalogue holds: crossing bound, surface, ends, move kinds, edges, cost model."""

    max_crossings: int
    surface: str = "plane"
    ends: str = "oriented"
    moves: tuple[str, ...] = PAPER_MOVES
    edges: bool = False
    costs: CostModel = field(default_factory=load_costs)

    def check(self) -> None:
        if self.max_crossings < 0:
            raise CatalogueError(f"--max-crossings must be >= 0, got {self.max_crossings}")
        if self.surface not in SURFACES:
            raise CatalogueError(f"surface must be plane or sphere, got {self.surface!r}")
        if self.ends not in ENDS:
            raise CatalogueError(f"ends must be oriented or unoriented, got {self.ends!r}")
        bad = [k for k in self.moves if k not in ALL_KINDS]
        if bad or not self.moves:
            raise CatalogueError(
                f"unknown move kind {bad[0]!r} (known: {', '.join(ALL_KINDS)})"
                if bad
                else "no move kinds given"
            )

    @property
    def fast(self) -> bool:
        """True if the kernel builder applies (plane, oriented, the paper's moves)."""
        return (self.surface, self.ends) == ("plane", "oriented") and set(self.moves) == set(
            PAPER_MOVES
        )

    def as_json(self) -> dict:
        return {
            "max_crossings": self.max_crossings,
            "surface": self.surface,
            "ends": self.ends,
            "moves": list(self.moves),
            "edges": self.edges,
            "cost_model": self.costs.name,
            "costs": self.costs.as_dict(),
        }


def settings_from_json(obj: dict) -> BuildSettings:
    """Inverse of :meth:`BuildSettings.as_json`."""
    costs = CostModel(obj["cost_model"], tuple((k, float(v)) for k, v in obj["costs"].items()))
    return BuildSettings(
        int(obj["max_crossings"]),
        obj["surface"],
        obj["ends"],
        tuple(obj["moves"]),
        bool(obj["edges"]),
        costs,
    )


# -- paths and the writer's lock ---------------------------------------------------------------
def default_catalogue_path() -> Path:
    """``$KNOTPLAN_CATALOG`` if set, else ``./knotplan.catalogue``."""
    return Path(os.environ.get(ENV_VAR) or DEFAULT_FILE)


def partial_path(path: str | Path) -> Path:
    """Where a build writes before it renames the directory onto ``path``."""
    p = Path(path)
    return p.with_name(p.name + ".partial")


def lock_path(path: str | Path) -> Path:
    p = Path(path)
    return p.with_name(p.name + ".lock")


def _previous_path(path: Path) -> Path:
    return path.with_name(path.name + ".previous")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def acquire_lock(path: Path) -> Path:
    """Take the one-writer lock beside ``path`` ("locked by pid N on HOST").

    A lock left by a dead process on this host is taken over; any other lock is refused.
    """
    lock = lock_path(path)
    text = f"locked by pid {os.getpid()} on {socket.gethostname()}\n"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            held = lock.read_text(errors="replace").strip()
            parts = held.split()
            stale = (
                len(parts) == 6
                and parts[:3] == ["locked", "by", "pid"]
                and parts[3].isdigit()
                and parts[5] == socket.gethostname()
                and not _pid_alive(int(parts[3]))
            )
            if not stale:
                raise CatalogueError(f"{path} is being built: {lock} says {held!r}") from None
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return lock
    raise CatalogueError(f"cannot take the lock {lock}")


def recover(path: Path) -> None:
    """Finish a commit that was killed between its two renames (see ``docs/catalogue.md``)."""
    prev = _previous_path(path)
    if prev.exists() and not path.exists():
        os.rename(prev, path)
    elif prev.exists():
        _remove(prev)


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


# -- writing -----------------------------------------------------------------------------------
class CatalogueWriter:
    """Writes one catalogue into ``PATH.partial/``; :meth:`commit` renames it onto ``PATH``.

    Holds the writer's lock from construction to :meth:`commit` or :meth:`abort`.
    """

    def __init__(self, path: str | Path, settings: BuildSettings) -> None:
        self.path = Path(path)
        self.lock = acquire_lock(self.path)
        try:
            recover(self.path)
            self.tmp = partial_path(self.path)
            _remove(self.tmp)
            self.tmp.mkdir(parents=True)
        except BaseException:
            self.lock.unlink(missing_ok=True)
            raise
        self.settings = settings
        self.started = time.time()
        self._writers: dict[str, pq.ParquetWriter] = {}
        self._files: dict[str, dict] = {}

    def _append(self, name: str, schema: pa.Schema, columns: dict) -> None:
        table = pa.Table.from_pydict(columns, schema=schema)
        if not table.num_rows:
            return
        if name not in self._writers:
            self._writers[name] = pq.ParquetWriter(
                self.tmp / name, schema, compression="zstd", write_statistics=["id", "crossings"]
            )
            self._files[name] = {"rows": 0, "first_id": int(table["id"][0].as_py())}
        self._writers[name].write_table(table, row_group_size=ROW_GROUP)
        self._files[name]["rows"] += table.num_rows

    def add_shadows(self, columns: dict) -> None:
        """Columns of :data:`SHADOW_SCHEMA` (ids consecutive from 0 over all calls)."""
        self._append("shadows.parquet", SHADOW_SCHEMA, columns)

    def add_states(self, crossings: int, columns: dict) -> None:
        """Columns of :data:`STATE_SCHEMA` for ``crossings``-crossing states, ids consecutive."""
        self._append(f"states-{crossings:02d}.parquet", STATE_SCHEMA, columns)

    def add_edges(self, columns: dict) -> None:
        """Columns ``src``, ``dst`` (state ids), ``move`` (index into the moves)."""
        t = pa.Table.from_pydict(columns, schema=EDGE_SCHEMA)
        name = "edges.parquet"
        if name not in self._writers:
            self._writers[name] = pq.ParquetWriter(self.tmp / name, EDGE_SCHEMA, compression="zstd")
            self._files[name] = {"rows": 0, "first_id": 0}
        self._writers[name].write_table(t, row_group_size=ROW_GROUP)
        self._files[name]["rows"] += t.num_rows

    def commit(self, info: dict) -> Path:
        """Write the manifest (``info``: moves, knots, stats, summary ...) and move into place."""
        for w in self._writers.values():
            w.close()
        self._writers.clear()
        manifest = {
            "application": APPLICATION,
            "schema_version": SCHEMA_VERSION,
            "settings": self.settings.as_json(),
            "built_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "build_seconds": round(time.time() - self.started, 3),
            "row_group": ROW_GROUP,
            "files": self._files,
            **info,
        }
        (self.tmp / MANIFEST).write_text(json.dumps(manifest), encoding="utf-8")
        prev = _previous_path(self.path)
        if self.path.exists() or self.path.is_symlink():
            os.rename(self.path, prev)
        os.rename(self.tmp, self.path)
        _remove(prev)
        self.lock.unlink(missing_ok=True)
        return self.path

    def abort(self) -> None:
        """Drop the partial directory; the previous catalogue stays as it was."""
        for w in self._writers.values():
            try:
                w.close()
            except Exception:  # noqa: BLE001 - a half-written file is deleted anyway
                pass
        self._writers.clear()
        _remove(self.tmp)
        self.lock.unlink(missing_ok=True)


# -- opening and validating --------------------------------------------------------------------
_REQUIRED = ("settings", "files", "moves", "knots", "stats", "row_group", "summary")


def _load_manifest(p: Path) -> dict:
    if p.is_file():
        with p.open("rb") as fh:
            head = fh.read(16)
        if head.startswith(b"SQLite format 3"):
            raise CatalogueError(
                f"{p} is an SQLite catalogue of an older knotplan; rebuild it with knotplan build"
            )
        raise CatalogueError(f"{p} is not a knotplan catalogue (a catalogue is a directory)")
    if not p.is_dir():
        raise CatalogueError(
            f"no catalogue at {p} (build one with: knotplan build --max-crossings 4)"
        )
    try:
        manifest = json.loads((p / MANIFEST).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CatalogueError(f"{p} is not a knotplan catalogue (no {MANIFEST})") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CatalogueError(
            f"{p} is not a knotplan catalogue: {MANIFEST} unreadable ({exc})"
        ) from None
    if not isinstance(manifest, dict) or manifest.get("application") != APPLICATION:
        raise CatalogueError(f"{p} is not a knotplan catalogue (wrong {MANIFEST})")
    if manifest.get("schema_version") != SCHEMA_VERSION:
        raise CatalogueError(
            f"{p} has catalogue schema {manifest.get('schema_version')!r}, this knotplan reads "
            f"{SCHEMA_VERSION}; rebuild it with knotplan build"
        )
    missing = [k for k in _REQUIRED if k not in manifest]
    if missing:
        raise CatalogueError(f"{p}: damaged {MANIFEST} (no {missing[0]!r})")
    return manifest


class Catalogue:
    """An open catalogue: the validated manifest, settings, and cached Parquet readers."""

    def __init__(self, path: Path, manifest: dict) -> None:
        self.path = path
        self.manifest = manifest
        try:
            self.settings = settings_from_json(manifest["settings"])
            self.moves: list[tuple[str, str]] = [(str(m), str(c)) for m, c in manifest["moves"]]
            self.knots: list[str] = [str(k) for k in manifest["knots"]]
            self.row_group = int(manifest["row_group"])
            self.files = {
                str(k): (int(v["rows"]), int(v["first_id"])) for k, v in manifest["files"].items()
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise CatalogueError(f"{path}: damaged {MANIFEST} ({exc!r})") from None
        self._readers: dict[str, pq.ParquetFile] = {}
        self._groups: dict[tuple[str, int], dict] = {}
        self._rg_starts: dict[str, np.ndarray] = {}
        self._db = None
        self.code_cache: dict[int, str] = {}
        self.state_files = sorted(
            (first, first + rows, name)
            for name, (rows, first) in self.files.items()
            if name.startswith("states-")
        )
        self.total = sum(rows for first, end, name in self.state_files for rows in [end - first])

    def file(self, name: str) -> Path:
        return self.path / name

    def reader(self, name: str) -> pq.ParquetFile:
        if name not in self._readers:
            with guard(self.path):
                self._readers[name] = pq.ParquetFile(self.file(name))
        return self._readers[name]

    def group(self, name: str, index: int) -> dict:
        """One row group of a file as numpy columns (a few are kept cached)."""
        key = (name, index)
        if key not in self._groups:
            with guard(self.path):
                table = self.reader(name).read_row_group(index)
            if len(self._groups) > 16:
                self._groups.pop(next(iter(self._groups)))
            self._groups[key] = {
                c: table[c].to_numpy(zero_copy_only=False) for c in table.column_names
            }
        return self._groups[key]

    def _starts(self, name: str) -> np.ndarray:
        """First row offset of each row group of a file."""
        if name not in self._rg_starts:
            meta = self.reader(name).metadata
            sizes = [meta.row_group(i).num_rows for i in range(meta.num_row_groups)]
            self._rg_starts[name] = np.concatenate(([0], np.cumsum(sizes)))
        return self._rg_starts[name]

    def row(self, name: str, row_id: int) -> dict:
        """Row ``row_id`` (its id) of a file whose ids are consecutive from its first id."""
        rows, first = self.files[name]
        off = row_id - first
        if not 0 <= off < rows:
            raise CatalogueError(f"{self.path}: id {row_id} outside {name}")
        starts = self._starts(name)
        gi = int(np.searchsorted(starts, off, side="right")) - 1
        g = self.group(name, gi)
        i = off - int(starts[gi])
        out = {c: v[i] for c, v in g.items()}
        if int(out["id"]) != row_id:
            raise CatalogueError(f"{self.path}: {name} is damaged (row {row_id} holds {out['id']})")
        return out

    def state_file_of(self, state_id: int) -> str:
        for first, end, name in self.state_files:
            if first <= state_id < end:
                return name
        raise CatalogueError(f"{self.path}: no state {state_id} (damaged predecessor link?)")

    def db(self):
        """A DuckDB connection with views ``states``, ``shadows`` (and ``edges``)."""
        if self._db is None:
            import duckdb

            self._db = duckdb.connect()
            names = [self.file(n).as_posix() for _f, _e, n in self.state_files]
            with guard(self.path):
                shadows = _q(self.file("shadows.parquet"))
                self._db.execute(f"CREATE VIEW shadows AS SELECT * FROM read_parquet('{shadows}')")
                self._db.execute(
                    "CREATE VIEW states AS SELECT * FROM read_parquet(["
                    + ", ".join(f"'{_q(Path(n))}'" for n in names)
                    + "])"
                )
        return self._db


def _q(p: Path) -> str:
    return p.as_posix().replace("'", "''")


class guard:
    """Context manager: Parquet / DuckDB / OS errors become a one-line :class:`CatalogueError`."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc is None or isinstance(exc, CatalogueError):
            return False
        import duckdb

        if isinstance(exc, pa.ArrowException | OSError | duckdb.Error | ValueError):
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CatalogueError(
                f"catalogue {self.path} is damaged or unreadable ({msg})"
            ) from None
        return False


def open_catalogue(path: str | Path | None = None) -> Catalogue:
    """Open a catalogue for reading; :class:`CatalogueError` if it is missing, foreign, of
    another schema or damaged (every file named by the manifest must be there, readable
    Parquet, with the row count the manifest records)."""
    p = Path(path) if path is not None else default_catalogue_path()
    if not p.exists() and _previous_path(p).exists():
        raise CatalogueError(
            f"no catalogue at {p}, but {_previous_path(p)} is there: a build was killed while "
            "moving its result into place; the next knotplan build restores it"
        )
    cat = Catalogue(p, _load_manifest(p))
    if "shadows.parquet" not in cat.files:
        raise CatalogueError(f"{p}: damaged {MANIFEST} (no shadows file)")
    for name, (rows, _first) in cat.files.items():
        f = cat.file(name)
        if not f.is_file():
            raise CatalogueError(f"{p} is damaged: {name} is missing")
        with guard(p):
            got = pq.read_metadata(f).num_rows
        if got != rows:
            raise CatalogueError(f"{p} is damaged: {name} has {got} rows, {rows} expected")
    return cat


def word_bytes(word) -> bytes:
    return bytes(int(x) for x in word)


def eps_bytes(eps) -> bytes:
    return bytes(1 if int(e) > 0 else 0 for e in eps)


def eps_from_bytes(b: bytes) -> tuple[int, ...]:
    return tuple(1 if x else -1 for x in b)


def over_of_mask(word: tuple[int, ...], mask: int) -> tuple[bool, ...]:
    """Over/under per passage of the state ``mask`` of a shadow (bit c = first passage over)."""
    seen = 0
    out = []
    for c in word:
        bit = bool((mask >> c) & 1)
        out.append(bit if not (seen >> c) & 1 else not bit)
        seen |= 1 << c
    return tuple(out)


def mask_of(word: tuple[int, ...], over: tuple[bool, ...]) -> int:
    mask, seen = 0, 0
    for c, o in zip(word, over, strict=True):
        if not (seen >> c) & 1:
            mask |= int(o) << c
            seen |= 1 << c
    return mask


def as_array(x, dtype) -> np.ndarray:
    return np.asarray(x, dtype=dtype)
