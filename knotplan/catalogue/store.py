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
from dataclasses import dataclass, field
from pathlib import Path

from knotplan.core.canonical import ENDS, SURFACES
from knotplan.core.moves import ALL_KINDS, PAPER_MOVES
from knotplan.errors import CatalogueError
from knotplan.limits import (
    MAX_BUILD_CROSSINGS,
    MAX_GENERIC_BUILD_CROSSINGS,
    MAX_LEVEL_ARRAY_BUILD_CROSSINGS,
)
from knotplan.planning.costs import CostModel, load_costs

#: The inverses of the paper's moves (the kernel builds with any of them too).
INVERSE_KINDS = ("R_I-", "C_I-", "C_T-")

SCHEMA_VERSION = 2
APPLICATION = "knotplan-catalogue"
ENV_VAR = "KNOTPLAN_CATALOG"
DEFAULT_FILE = "knotplan.catalogue"
MANIFEST = "catalogue.json"
ROW_GROUP = 1 << 16  # rows per Parquet row group: a point lookup reads one group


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
        limit, what = MAX_GENERIC_BUILD_CROSSINGS, "generic"
        if self.fast:
            limit, what = MAX_BUILD_CROSSINGS, "kernel"
            if self.ends == "unoriented" or self.settled:
                limit, what = MAX_LEVEL_ARRAY_BUILD_CROSSINGS, "kernel (level-array)"
        if self.max_crossings > limit:
            raise CatalogueError(
                f"--max-crossings {self.max_crossings} is above the limit of {limit} for "
                f"{what} builds (docs/limits.md)"
            )
        if self.surface not in SURFACES:
            raise CatalogueError(f"surface must be plane or sphere, got {self.surface!r}")
        if self.ends not in ENDS:
            raise CatalogueError(f"ends must be oriented or unoriented, got {self.ends!r}")
        if refined := self.costs.variants():
            raise CatalogueError(
                f"cost model {self.costs.name} prices {next(iter(refined))} apart from its"
                " class; catalogues price by class only (plan without --catalog for it)"
            )
        bad = [k for k in self.moves if k not in ALL_KINDS]
        if bad or not self.moves:
            raise CatalogueError(
                f"unknown move kind {bad[0]!r} (known: {', '.join(ALL_KINDS)})"
                if bad
                else "no move kinds given"
            )

    @property
    def fast(self) -> bool:
        """True if the kernel builder applies: the paper's moves and any others; plane or
        sphere; oriented, or unoriented with a move set that reversal maps to itself (``C_I-``
        with ``C_T-``), so that a state and its reversal cost the same."""
        moves = set(self.moves)
        symmetric = ("C_I-" in moves) == ("C_T-" in moves)
        return set(PAPER_MOVES) <= moves and (self.ends == "oriented" or symmetric)

    @property
    def settled(self) -> bool:
        """True if the move set goes beyond the paper's three (costs need
        :mod:`knotplan.catalogue.settle`, not the layered programme alone)."""
        return bool(set(self.moves) - set(PAPER_MOVES))

    @property
    def inverse(self) -> bool:
        """True if some inverse move (``R_I-``, ``C_I-``, ``C_T-``) is in the move set."""
        return bool(set(self.moves) & set(INVERSE_KINDS))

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


def previous_path(path: Path) -> Path:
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
    prev = previous_path(path)
    if prev.exists() and not path.exists():
        os.rename(prev, path)
    elif prev.exists():
        remove_path(prev)


def remove_path(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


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
            #: move ids from here on name the move on the predecessor traced from its other end
            self.mirror_offset = int(manifest.get("mirror_offset", len(self.moves)))
            self.row_group = int(manifest["row_group"])
            self.files = {
                str(k): (int(v["rows"]), int(v["first_id"]), int(v["bytes"]))
                for k, v in manifest["files"].items()
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise CatalogueError(f"{path}: damaged {MANIFEST} ({exc!r})") from None
        self._readers: dict = {}
        self._groups: dict[tuple[str, int], dict] = {}
        self._rg_starts: dict = {}
        self._db = None
        self.code_cache: dict[int, str] = {}
        self.state_files = self._ranges("states-")
        self.shadow_files = self._ranges("shadows-")
        self.tree_files = self._ranges("tree-")
        self.total = sum(end - first for first, end, _n in self.state_files)

    def _ranges(self, prefix: str) -> list[tuple[int, int, str]]:
        return sorted(
            (first, first + rows, name)
            for name, (rows, first, _b) in self.files.items()
            if name.startswith(prefix)
        )

    def file(self, name: str) -> Path:
        return self.path / name

    def reader(self, name: str):
        if name not in self._readers:
            import pyarrow.parquet as pq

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

    def _starts(self, name: str):
        """First row offset of each row group of a file."""
        import numpy as np

        if name not in self._rg_starts:
            with guard(self.path):
                meta = self.reader(name).metadata
                sizes = [meta.row_group(i).num_rows for i in range(meta.num_row_groups)]
            self._rg_starts[name] = np.concatenate(([0], np.cumsum(sizes)))
        return self._rg_starts[name]

    def row(self, name: str, row_id: int) -> dict:
        """Row ``row_id`` (its id) of a file whose ids are consecutive from its first id."""
        import numpy as np

        rows, first, _b = self.files[name]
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

    def _file_of(self, ranges, row_id: int, what: str) -> str:
        for first, end, name in ranges:
            if first <= row_id < end:
                return name
        raise CatalogueError(f"{self.path}: no {what} {row_id} (damaged link?)")

    def state(self, state_id: int) -> dict:
        return self.row(self._file_of(self.state_files, state_id, "state"), state_id)

    def shadow(self, shadow_id: int) -> dict:
        return self.row(self._file_of(self.shadow_files, shadow_id, "shadow"), shadow_id)

    def tree(self, shadow_id: int) -> dict:
        """The construction-tree row of a shadow (kernel builds only)."""
        return self.row(self._file_of(self.tree_files, shadow_id, "tree entry"), shadow_id)

    def db(self):
        """A DuckDB connection with views ``states`` and ``shadows`` over the Parquet files."""
        if self._db is None:
            import duckdb

            self._db = duckdb.connect()
            with guard(self.path):
                for view, ranges in (("shadows", self.shadow_files), ("states", self.state_files)):
                    files = ", ".join(f"'{_q(self.file(n))}'" for _f, _e, n in ranges)
                    self._db.execute(f"CREATE VIEW {view} AS SELECT * FROM read_parquet([{files}])")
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
        import pyarrow as pa

        if isinstance(exc, pa.ArrowException | OSError | duckdb.Error | ValueError):
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CatalogueError(
                f"catalogue {self.path} is damaged or unreadable ({msg})"
            ) from None
        return False


def open_catalogue(path: str | Path | None = None) -> Catalogue:
    """Open a catalogue for reading; :class:`CatalogueError` if it is missing, foreign, of
    another schema or damaged (every file named by the manifest must be there with the size
    the manifest records; a file damaged inside fails when read, with the same error)."""
    p = Path(path) if path is not None else default_catalogue_path()
    if not p.exists() and previous_path(p).exists():
        raise CatalogueError(
            f"no catalogue at {p}, but {previous_path(p)} is there: a build was killed while "
            "moving its result into place; the next knotplan build restores it"
        )
    cat = Catalogue(p, _load_manifest(p))
    if not cat.shadow_files or not cat.state_files:
        raise CatalogueError(f"{p}: damaged {MANIFEST} (no shadow or state files)")
    for name, (_rows, _first, size) in cat.files.items():
        f = cat.file(name)
        if not f.is_file():
            raise CatalogueError(f"{p} is damaged: {name} is missing")
        if f.stat().st_size != size:
            raise CatalogueError(
                f"{p} is damaged: {name} has {f.stat().st_size} bytes, {size} expected"
            )
    return cat


def word_bytes(word) -> bytes:
    return bytes(int(x) for x in word)


def eps_bytes(eps) -> bytes:
    return bytes(1 if int(e) > 0 else 0 for e in eps)


def eps_from_bytes(b: bytes) -> tuple[int, ...]:
    return tuple(1 if x else -1 for x in b)
