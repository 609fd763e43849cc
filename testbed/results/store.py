"""The results database: SQLite, one row per episode, written only by the parent process.

Each row is committed in its own transaction, so a run killed at any moment (even with
SIGKILL) leaves only whole rows behind; SQLite's journal rolls back a half-written one.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import sqlite3
import sys
import zlib
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from testbed.errors import TestbedError
from testbed.evaluation.metrics import METRICS, sql_type
from testbed.evaluation.result import IDENTITY_FIELDS

# Libraries whose versions every stored result records: (column prefix, distribution name).
VERSIONED = (("pybullet", "pybullet"), ("ompl", "ompl"), ("numpy", "numpy"), ("opencv", "opencv-python-headless"))
SCHEMA_VERSION = 1  # raised only for a change that adding columns cannot express
_JSON_COLUMNS = ("params", "planner_stats")
_ARRAY_COLUMNS = ("trajectory", "global_path")
_KEY_COLUMNS = ("key", "world_file", "world_sha256", "project_version",
                *(f"{name}_version" for name, _ in VERSIONED), "numpy_simd", "video", "created_at")


def _result_columns() -> list[str]:
    """Every column of a result, in order: identity, the metrics table, JSON, arrays."""
    return [*IDENTITY_FIELDS, *(m.name for m in METRICS), *_JSON_COLUMNS, *_ARRAY_COLUMNS]


def _column_types() -> dict[str, str]:
    types = {c: "TEXT" for c in _KEY_COLUMNS}
    types.update({"seed": "INTEGER", "success": "INTEGER", **{c: "TEXT" for c in _JSON_COLUMNS},
                  **{c: "BLOB" for c in _ARRAY_COLUMNS}})
    types.update({m.name: sql_type(m) for m in METRICS})
    return types


def stored_columns() -> list[str]:
    """The episodes table's columns, as `ResultsDB.rows()` gives them."""
    return list(dict.fromkeys(["key", *_KEY_COLUMNS, *_result_columns()]))


def _derivations(columns: list[str]) -> dict[str, Callable[[Mapping[str, Any]], Any]]:
    """The metrics among `columns` that rows stored before they existed can have derived from their other columns
    (the migration writes them; a read-only open gives them on reading)."""
    return {m.name: m.derive for m in METRICS if m.name in columns and m.derive is not None}


_NPY_MAGIC = b"\x93NUMPY"


def pack_array(array: np.ndarray) -> bytes:
    """A float32 array as .npy bytes: `np.load(io.BytesIO(blob))` reads it without this project."""
    buffer = io.BytesIO()
    np.save(buffer, np.ascontiguousarray(array, dtype=np.float32), allow_pickle=False)
    return buffer.getvalue()


def unpack_array(blob: bytes | None) -> np.ndarray:
    if not blob:
        return np.zeros((0, 0), dtype=np.float32)
    if blob.startswith(_NPY_MAGIC):
        return np.load(io.BytesIO(blob), allow_pickle=False)
    # Release 0.2.0 and before: the column count, then the zlib-compressed float32 values.
    columns = blob[0]
    flat = np.frombuffer(zlib.decompress(blob[1:]), dtype=np.float32)
    return flat.reshape(-1, columns) if columns else flat


_SQLITE_HEADER = b"SQLite format 3\x00"
_OURS = {"episodes", "meta"}


def check_results_file(path: Path, *, writable: bool = True) -> None:
    """Refuse, before anything is written, a file that is not a results database of ours.

    Read only: the file stays byte for byte as it was. An absent or empty file is a new database.
    """
    advice = "give another --out folder, or move the file away"
    if path.is_dir():
        raise TestbedError(f"{path}: is a folder, where the results database should be; {advice}")
    if not path.exists():
        return
    try:
        with path.open("rb") as f:
            header = f.read(len(_SQLITE_HEADER))
    except OSError as exc:
        raise TestbedError(f"{path}: cannot be read ({exc.strerror}); {advice}") from None
    if not header:
        return
    if header != _SQLITE_HEADER:
        raise TestbedError(f"{path}: is not an SQLite database (another program's file, or a damaged copy?); "
                           f"{advice}")
    try:
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30)
        try:
            tables = {row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            version = (conn.execute("SELECT value FROM meta WHERE name='schema_version'").fetchone()
                       if "meta" in tables else None)
            health = conn.execute("PRAGMA quick_check").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise TestbedError(f"{path}: is a damaged or unreadable SQLite database ({exc}); {advice}") from None
    if health != "ok":
        raise TestbedError(f"{path}: is a damaged SQLite database ({health}); {advice}")
    if tables and not _OURS <= tables:
        raise TestbedError(f"{path}: is another program's database (tables: {', '.join(sorted(tables))}); {advice}")
    if version is not None and version[0] != str(SCHEMA_VERSION):
        raise TestbedError(f"{path}: results database schema {version[0]}, this testbed reads and writes "
                           f"{SCHEMA_VERSION} (a newer release wrote it?); {advice}")
    if writable and not os.access(path, os.W_OK):
        raise TestbedError(f"{path}: is read-only; make it writable or {advice}")


LOCK_NAME = ".testbed.lock"


@contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """One sweep per output folder at a time: an exclusive lock on FOLDER/.testbed.lock.

    The operating system drops the lock when its holder ends, however it ends (kill -9 included), so a
    lock left by a killed run never blocks the next one. The file names the holder, for the message.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by worker processes (O_CLOEXEC)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 400, 0).decode(errors="replace").strip() or "another process"
        os.close(fd)
        raise TestbedError(f"{folder}: another testbed run is writing there ({holder}); wait for it to end, "
                           "or give another --out folder") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"process {os.getpid()}: {' '.join(sys.argv[:1] + sys.argv[1:8])}".encode(), 0)
    try:
        yield
    finally:
        os.close(fd)


class ResultsDB:
    def __init__(self, path: Path, *, read_only: bool = False) -> None:
        self.path = path
        check_results_file(path, writable=not read_only)
        if read_only and not path.is_file():
            raise TestbedError(f"{path}: no results database there")
        if read_only:  # exports and analysis: never a write, not even the schema's
            self.conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=30)
            self.added_columns: list[str] = []
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        self.conn = sqlite3.connect(str(path), timeout=30)
        self.conn.execute("PRAGMA journal_mode=WAL")
        self.conn.execute("PRAGMA synchronous=FULL")
        types = _column_types()
        wanted = [c for c in (*_KEY_COLUMNS, *_result_columns()) if c != "key"]
        columns = [f"{c} {types.get(c, '')}".strip() for c in dict.fromkeys(wanted)]
        with self.conn:
            self.conn.execute(f"CREATE TABLE IF NOT EXISTS episodes (key TEXT PRIMARY KEY, {', '.join(columns)})")
            self.conn.execute("CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT)")
            self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
        version = self.conn.execute("SELECT value FROM meta WHERE name='schema_version'").fetchone()[0]
        if version != str(SCHEMA_VERSION):
            raise TestbedError(f"{path}: results database schema {version}, this testbed writes {SCHEMA_VERSION}; "
                               "use another --out folder")
        self.added_columns = self._migrate(wanted, types)

    def _migrate(self, wanted: list[str], types: dict[str, str]) -> list[str]:
        """Add the columns a database from an earlier release lacks (a new metric, a new version field).

        Rows stored before have NULL there; they still count as done, so the run resumes.
        """
        have = {row[1] for row in self.conn.execute("PRAGMA table_info(episodes)")}
        missing = [c for c in dict.fromkeys(wanted) if c not in have]
        derived = _derivations(missing)
        with self.conn:  # one transaction: the new columns and the values derived for the old rows, or nothing
            for column in missing:
                self.conn.execute(f"ALTER TABLE episodes ADD COLUMN {column} {types.get(column, '')}".rstrip())
            if derived:
                scalars = [c for c in dict.fromkeys(["key", *have]) if c not in _ARRAY_COLUMNS]  # no blobs read
                cursor = self.conn.execute(f"SELECT {', '.join(scalars)} FROM episodes")
                rows = [dict(zip(scalars, values)) for values in cursor]
                for name, derive in derived.items():
                    self.conn.executemany(f"UPDATE episodes SET {name} = ? WHERE key = ?",
                                          [(v, r["key"]) for r in rows if (v := derive(r)) is not None])
        return missing

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> ResultsDB:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def keys(self) -> set[str]:
        return {row[0] for row in self.conn.execute("SELECT key FROM episodes")}

    def insert(self, key: str, result: dict[str, Any], extra: dict[str, Any]) -> None:
        """One episode, atomically. `result` is EpisodeResult.to_dict() plus the arrays."""
        row: dict[str, Any] = {"key": key, "created_at": datetime.now(timezone.utc).isoformat(), **extra}
        for column in _result_columns():
            value = result.get(column)
            if column in _JSON_COLUMNS:
                value = json.dumps(value, sort_keys=True)
            elif column in _ARRAY_COLUMNS:
                value = pack_array(value if value is not None else np.zeros((0, 2)))
            elif isinstance(value, bool):
                value = int(value)
            row[column] = value
        names = list(row)
        try:
            with self.conn:  # a transaction: the whole row or nothing
                self.conn.execute(f"INSERT OR REPLACE INTO episodes ({', '.join(names)}) VALUES "
                                  f"({', '.join('?' for _ in names)})", [row[n] for n in names])
        except (sqlite3.OperationalError, OSError) as exc:  # a full disk, a file size limit, a vanished folder
            stored = self.count()
            raise TestbedError(f"{self.path}: cannot store another episode ({exc}); the {stored} stored before "
                               "are intact: free some space and run the same command again to resume") from None

    def rows(self, where: str = "", args: tuple = ()) -> Iterator[dict[str, Any]]:
        cursor = self.conn.execute(f"SELECT * FROM episodes {where} ORDER BY world, planner, seed, model", args)
        names = [d[0] for d in cursor.description]
        underived = _derivations([m.name for m in METRICS if m.name not in names])  # an old file, read only
        for values in cursor:
            row = dict(zip(names, values))
            for name, derive in underived.items():
                row[name] = derive(row)
            for column in _JSON_COLUMNS:
                row[column] = json.loads(row[column]) if row[column] else {}
            for column in _ARRAY_COLUMNS:
                row[column] = unpack_array(row[column])
            row["success"] = bool(row["success"])
            yield row

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])


def export_csv(db_path: Path, csv_path: Path) -> int:
    """One line per episode: every scalar column (arrays left out, JSON kept as text)."""
    import csv

    with ResultsDB(db_path, read_only=True) as db:
        rows = list(db.rows())
    columns = [c for c in ("key", *(_result_columns()), *_KEY_COLUMNS[1:]) if c not in _ARRAY_COLUMNS]
    columns = list(dict.fromkeys(columns))
    tmp = csv_path.with_name(f".{csv_path.name}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: json.dumps(row[k], sort_keys=True) if k in _JSON_COLUMNS else row.get(k)
                             for k in columns})
    tmp.replace(csv_path)
    return len(rows)
