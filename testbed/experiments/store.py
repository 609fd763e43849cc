"""The results database: SQLite, one row per episode, written only by the parent process.

Each row is committed in its own transaction, so a run killed at any moment (even with
SIGKILL) leaves only whole rows behind; SQLite's journal rolls back a half-written one.
"""

from __future__ import annotations

import io
import json
import sqlite3
import zlib
from collections.abc import Iterator
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from testbed.errors import TestbedError
from testbed.evaluation.metrics import METRICS
from testbed.evaluation.result import IDENTITY_FIELDS
from testbed.experiments.jobs import VERSIONED

SCHEMA_VERSION = 1  # raised only for a change that adding columns cannot express
_JSON_COLUMNS = ("params", "planner_stats")
_ARRAY_COLUMNS = ("trajectory", "global_path")
_KEY_COLUMNS = ("key", "world_file", "world_sha256", "project_version",
                *(f"{name}_version" for name, _ in VERSIONED), "video", "created_at")


def _result_columns() -> list[str]:
    """Every column of a result, in order: identity, the metrics table, JSON, arrays."""
    return [*IDENTITY_FIELDS, *(m.name for m in METRICS), *_JSON_COLUMNS, *_ARRAY_COLUMNS]


def _column_types() -> dict[str, str]:
    types = {c: "TEXT" for c in _KEY_COLUMNS}
    types.update({"seed": "INTEGER", "success": "INTEGER", **{c: "TEXT" for c in _JSON_COLUMNS},
                  **{c: "BLOB" for c in _ARRAY_COLUMNS}})
    types.update({m.name: "INTEGER" if m.kind is int else "REAL" for m in METRICS})
    return types


def stored_columns() -> list[str]:
    """The episodes table's columns, as `ResultsDB.rows()` gives them."""
    return list(dict.fromkeys(["key", *_KEY_COLUMNS, *_result_columns()]))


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


class ResultsDB:
    def __init__(self, path: Path) -> None:
        self.path = path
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
        with self.conn:
            for column in missing:
                self.conn.execute(f"ALTER TABLE episodes ADD COLUMN {column} {types.get(column, '')}".rstrip())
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
        with self.conn:  # a transaction: the whole row or nothing
            self.conn.execute(f"INSERT OR REPLACE INTO episodes ({', '.join(names)}) VALUES "
                              f"({', '.join('?' for _ in names)})", [row[n] for n in names])

    def rows(self, where: str = "", args: tuple = ()) -> Iterator[dict[str, Any]]:
        cursor = self.conn.execute(f"SELECT * FROM episodes {where} ORDER BY world, planner, seed, model", args)
        names = [d[0] for d in cursor.description]
        for values in cursor:
            row = dict(zip(names, values))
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

    with ResultsDB(db_path) as db:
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
