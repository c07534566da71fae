"""The recordings index: one SQLite row per recording, so that a folder of 10,000 lists,
filters and sorts in milliseconds, and a researcher's notes and tags on each.

The MCAP files stay the source of truth. ``RecordingIndex.sync()`` compares the folder
with the index (name, size and modification time of every entry, one ``lstat`` each)
and reads only what is new or changed; an index that is missing, damaged, of another
version or not a regular file is rebuilt from the files (or, when it cannot be written,
kept in memory). Notes and tags are written to ``notes/<name>.json`` beside the
recordings first (atomically) and copied into the index, so they survive a deleted or
rebuilt index as well as a restart.

SQLite in WAL mode: readers (a second server, ``vgc recordings ls``) never wait for the
writer. One connection per index object, guarded by a lock (the server calls it from
worker threads).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import re
import sqlite3
import stat
import threading
from dataclasses import dataclass
from pathlib import Path

from ..errors import InvalidParameter
from .names import display_name, resolve_recording
from .reader import RecordingSummary, _listed

__all__ = ["RecordingIndex", "INDEX_NAME", "NOTES_FOLDER", "SORT_KEYS", "Query", "TAG_RULE"]

log = logging.getLogger("vgc.index")

INDEX_NAME = "index.sqlite"
NOTES_FOLDER = "notes"
SCHEMA_VERSION = 2
SORT_KEYS = ("start_time", "name", "duration_s", "mean_S", "mean_S_osc", "path_kind",
             "controller", "status", "size_bytes")  # fmt: skip
TAG_RULE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.+-]{0,39}$")
TAGS_MAX = 20
NOTES_MAX = 10_000
LISTINGS_CACHED = 16
"""Distinct listings kept (keyed by query and index version): a dashboard's polls."""
_COLUMNS = ("name", "start_time", "duration_s", "backend", "controller", "path_kind", "mean_S",
            "mean_S_osc", "status", "steps", "size_bytes", "problem", "experiment",
            "condition")  # fmt: skip
_SCHEMA = f"""
CREATE TABLE recordings (
    name TEXT PRIMARY KEY, file_size INTEGER NOT NULL, mtime_ns INTEGER NOT NULL,
    start_time TEXT, duration_s REAL, backend TEXT, controller TEXT, path_kind TEXT,
    mean_S REAL, mean_S_osc REAL, status TEXT, steps INTEGER, size_bytes INTEGER,
    problem TEXT, experiment TEXT, condition TEXT,
    notes TEXT NOT NULL DEFAULT '', tags TEXT NOT NULL DEFAULT '[]',
    doc TEXT NOT NULL
);
CREATE TABLE tags (name TEXT NOT NULL, tag TEXT NOT NULL, PRIMARY KEY (name, tag));
CREATE INDEX tags_by_tag ON tags (tag);
CREATE INDEX by_start ON recordings (start_time);
CREATE INDEX by_experiment ON recordings (experiment);
PRAGMA user_version = {SCHEMA_VERSION};
"""


@dataclass(frozen=True)
class Query:
    """What to list: filters (None: any), the sort key and direction, a page."""

    path_kind: str | None = None
    controller: str | None = None
    status: str | None = None
    tag: str | None = None
    experiment: str | None = None
    text: str | None = None
    """A substring of the name, the notes or the condition (case-insensitive)."""
    sort: str = "start_time"
    descending: bool = True
    limit: int | None = None
    offset: int = 0

    def __post_init__(self) -> None:
        if self.sort not in SORT_KEYS:
            raise InvalidParameter("sort", self.sort, "one of " + ", ".join(SORT_KEYS))


class RecordingIndex:
    """The index of one recordings folder (``folder/index.sqlite``)."""

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        self.path = self.folder / INDEX_NAME
        self._lock = threading.Lock()
        self.in_memory = False
        """True when the index could not be kept on disk (it is rebuilt each start)."""
        self._version = 0
        """Counts this object's changes to the index (the listing cache's key)."""
        self._listings: dict[tuple, bytes] = {}
        self._db = self._connect()
        self._inode = self._current_inode()
        self._known: dict[str, tuple[int, int]] = {}
        """Name -> (size, mtime) as indexed, mirrored here (read again when another
        process has written the index: ``PRAGMA data_version``)."""
        self._known_dv: int | None = None

    # -- connection ------------------------------------------------------------------
    def _connect(self) -> sqlite3.Connection:
        try:
            st = os.lstat(self.path)
            if not stat.S_ISREG(st.st_mode):  # a link, folder or pipe in its place
                log.warning("%s is not a regular file: index kept in memory", INDEX_NAME)
                return self._memory()
        except FileNotFoundError:
            pass
        except OSError:
            return self._memory()
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(self.path, check_same_thread=False, timeout=5.0)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
            if db.execute("PRAGMA user_version").fetchone()[0] != SCHEMA_VERSION:
                self._reset(db)
            db.execute("SELECT count(*) FROM recordings").fetchone()
            db.execute("PRAGMA quick_check").fetchone()
            return db
        except sqlite3.DatabaseError as err:  # damaged or not SQLite at all: start over
            log.warning("%s unusable (%s): rebuilt from the recordings", INDEX_NAME, err)
            with contextlib.suppress(NameError, sqlite3.Error):
                db.close()
            return self._rebuilt_file()
        except OSError as err:  # the folder cannot be written
            log.warning("%s cannot be written (%s): index kept in memory", INDEX_NAME, err)
            return self._memory()

    def _data_version(self) -> int:
        """Changes when another connection (another process) commits to the index."""
        return self._db.execute("PRAGMA data_version").fetchone()[0]

    def _current_inode(self) -> int | None:
        try:
            return None if self.in_memory else os.lstat(self.path).st_ino
        except OSError:
            return None

    def _reopen_if_replaced(self) -> None:
        """The index file was deleted or replaced under a running server: start over
        on a new one (the recordings and notes files hold everything it held)."""
        if self.in_memory or self._current_inode() == self._inode:
            return
        with self._lock:
            with contextlib.suppress(sqlite3.Error):
                self._db.close()
            self._db = self._connect()
            self._inode = self._current_inode()
            self._known, self._known_dv = {}, None
            self._version += 1

    def _rebuilt_file(self) -> sqlite3.Connection:
        for suffix in ("", "-wal", "-shm"):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(str(self.path) + suffix)
        try:
            db = sqlite3.connect(self.path, check_same_thread=False, timeout=5.0)
            db.execute("PRAGMA journal_mode=WAL")
            self._reset(db)
            return db
        except (sqlite3.Error, OSError):
            return self._memory()

    def _memory(self) -> sqlite3.Connection:
        self.in_memory = True
        db = sqlite3.connect(":memory:", check_same_thread=False)
        self._reset(db)
        return db

    @staticmethod
    def _reset(db: sqlite3.Connection) -> None:
        db.executescript("DROP TABLE IF EXISTS tags; DROP TABLE IF EXISTS recordings;" + _SCHEMA)
        db.commit()

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # -- keeping it true ---------------------------------------------------------------
    def sync(self) -> dict[str, int]:
        """Bring the index in line with the folder: new and changed files read, gone
        ones dropped. Returns how many rows were added, updated and removed."""
        self._reopen_if_replaced()
        seen = self._scan()
        with self._lock:
            dv = self._data_version()
            if dv != self._known_dv:
                self._known = {n: (s, m) for n, s, m in self._db.execute(
                    "SELECT name, file_size, mtime_ns FROM recordings")}  # fmt: skip
                self._known_dv = dv
            known = dict(self._known)
        changed = [n for n, (size, mtime, _) in seen.items() if known.get(n) != (size, mtime)]
        gone = [n for n in known if n not in seen]
        rows = []
        for name in changed:
            size, mtime, on_disk = seen[name]
            summary = _listed(self.folder, on_disk)
            if summary is None:
                continue  # deleted meanwhile
            rows.append((name, size, mtime, summary, self._notes_of(on_disk)))
        with self._lock:
            for name, size, mtime, summary, (notes, tags) in rows:
                self._put(name, size, mtime, summary, notes, tags)
            for name in gone:
                self._db.execute("DELETE FROM recordings WHERE name = ?", (name,))
                self._db.execute("DELETE FROM tags WHERE name = ?", (name,))
                self._known.pop(name, None)
                self._version += 1
            self._db.commit()
        added = sum(1 for n in changed if n not in known)
        return {"added": added, "updated": len(rows) - added, "removed": len(gone)}

    def _scan(self) -> dict[str, tuple[int, int, str]]:
        """Per entry that looks like a recording (as ``reader._entries`` selects them),
        keyed by its displayed name (valid UTF-8, as the index stores it): (size,
        mtime, the name on disk). One directory scan, ``DirEntry.stat`` without
        following links and no path objects (10,000 entries: ~45 ms here)."""
        seen: dict[str, tuple[int, int, str]] = {}
        try:
            with os.scandir(self.folder) as it:
                for entry in it:
                    name = entry.name
                    if not name.endswith(".mcap") or name.startswith("."):
                        continue
                    try:
                        st = entry.stat(follow_symlinks=False)
                    except OSError:
                        continue
                    shown = name if name.isascii() else display_name(name)
                    seen[shown] = (st.st_size, st.st_mtime_ns, name)
        except (FileNotFoundError, NotADirectoryError):
            pass
        return seen

    def rebuild(self) -> dict[str, int]:
        """Forget everything and read every file again (notes from their files)."""
        with self._lock:
            self._reset(self._db)
            self._known, self._known_dv = {}, None
            self._version += 1
        return self.sync()

    def _put(self, name: str, size: int, mtime: int, s: RecordingSummary, notes: str,
             tags: list[str]) -> None:  # fmt: skip
        values = [getattr(s, c) for c in _COLUMNS]
        values[0] = name
        doc = _doc(dict(zip(_COLUMNS, values, strict=True)), notes, tags)
        self._db.execute(
            f"INSERT OR REPLACE INTO recordings (file_size, mtime_ns, notes, tags, doc, "
            f"{', '.join(_COLUMNS)}) VALUES (?, ?, ?, ?, ?, {', '.join('?' * len(_COLUMNS))})",
            (size, mtime, notes, json.dumps(tags), doc, *values),
        )
        self._known[name] = (size, mtime)
        self._version += 1
        self._db.execute("DELETE FROM tags WHERE name = ?", (name,))
        self._db.executemany("INSERT INTO tags (name, tag) VALUES (?, ?)",
                             [(name, t) for t in tags])  # fmt: skip

    # -- asking ------------------------------------------------------------------------
    def query(self, q: Query = Query(), *, sync: bool = True) -> list[dict[str, object]]:
        """Rows as the API lists them (summary fields, notes, tags), filtered and sorted."""
        return json.loads(self.query_json(q, sync=sync))

    def query_json(self, q: Query = Query(), *, sync: bool = True) -> bytes:
        """``query`` as the JSON array the API sends: each row's JSON object is stored
        with it (``doc``), so a listing joins strings instead of building 10,000 dicts;
        an unchanged index answers a repeated query from a small cache."""
        if sync:
            self.sync()
        where: list[str] = []
        args: list[str | int] = []
        for column, value in (("path_kind", q.path_kind), ("controller", q.controller),
                              ("status", q.status), ("experiment", q.experiment)):  # fmt: skip
            if value is not None:
                where.append(f"{column} = ?")
                args.append(value)
        if q.tag is not None:
            where.append("name IN (SELECT name FROM tags WHERE tag = ?)")
            args.append(q.tag)
        if q.text:
            where.append("(instr(lower(name), ?) OR instr(lower(notes), ?) "
                         "OR instr(lower(coalesce(condition, '')), ?))")  # fmt: skip
            args += [q.text.lower()] * 3
        sql = "SELECT doc FROM recordings"
        if where:
            sql += " WHERE " + " AND ".join(where)
        direction = "DESC" if q.descending else "ASC"
        sql += f" ORDER BY {q.sort} IS NULL, {q.sort} {direction}, name {direction}"
        if q.limit is not None:
            sql += " LIMIT ? OFFSET ?"
            args += [q.limit, q.offset]
        with self._lock:
            key = (sql, tuple(args), self._version, self._data_version())
            cached = self._listings.get(key)
            if cached is not None:
                return cached
            rows = self._db.execute(sql, args).fetchall()
            body = ("[" + ",".join(r[0] for r in rows) + "]").encode()
            if len(self._listings) >= LISTINGS_CACHED:
                self._listings.clear()
            self._listings[key] = body
            return body

    def all_tags(self) -> list[tuple[str, int]]:
        """Every tag in use with how many recordings carry it, most used first."""
        with self._lock:
            return self._db.execute("SELECT tag, count(*) FROM tags GROUP BY tag "
                                    "ORDER BY count(*) DESC, tag").fetchall()  # fmt: skip

    # -- notes and tags ------------------------------------------------------------------
    def annotate(self, name: str, notes: str | None = None,
                 tags: list[str] | None = None) -> dict[str, object]:  # fmt: skip
        """Set a recording's notes and/or tags (None: unchanged): written to its notes
        file first, then to the index. Returns the recording's row."""
        path = resolve_recording(self.folder, name)  # UnknownRecording, unsafe names
        old_notes, old_tags = self._notes_of(path.name)
        notes = old_notes if notes is None else _checked_notes(notes)
        tags = old_tags if tags is None else _checked_tags(tags)
        self._write_notes(path.name, notes, tags)
        self.sync()
        with self._lock:
            found = self._db.execute("SELECT doc FROM recordings WHERE name = ?",
                                     (path.name,)).fetchone()  # fmt: skip
            doc = _doc(json.loads(found[0]), notes, tags) if found else None
            self._db.execute("UPDATE recordings SET notes = ?, tags = ?, doc = ? WHERE name = ?",
                             (notes, json.dumps(tags), doc, path.name))  # fmt: skip
            self._version += 1
            self._db.execute("DELETE FROM tags WHERE name = ?", (path.name,))
            self._db.executemany("INSERT INTO tags (name, tag) VALUES (?, ?)",
                                 [(path.name, t) for t in tags])  # fmt: skip
            self._db.commit()
        rows = [r for r in self.query(Query(text=None), sync=False) if r["name"] == path.name]
        return rows[0] if rows else {"name": path.name, "notes": notes, "tags": tags}

    def forget(self, name: str) -> None:
        """A recording was deleted: drop its notes file (the row goes at the next sync)."""
        with contextlib.suppress(FileNotFoundError, OSError):
            os.unlink(self._notes_path(name))

    def _notes_path(self, name: str) -> Path:
        return self.folder / NOTES_FOLDER / f"{name}.json"

    def _notes_of(self, name: str) -> tuple[str, list[str]]:
        """(notes, tags) from the recording's notes file; empty when there is none or it
        cannot be read (never through a link; a damaged one is logged and ignored)."""
        try:
            fd = os.open(self._notes_path(name), os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            return "", []
        try:
            with os.fdopen(fd, "rb") as f:
                if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                    raise ValueError("not a regular file")
                d = json.loads(f.read(NOTES_MAX * 8))
            return _checked_notes(d.get("notes", "")), _checked_tags(d.get("tags", []))
        except (OSError, ValueError, AttributeError, TypeError, InvalidParameter) as err:
            log.warning("notes of %s ignored: %s", display_name(name), err)
            return "", []

    def _write_notes(self, name: str, notes: str, tags: list[str]) -> None:
        target = self._notes_path(name)
        try:
            target.parent.mkdir(exist_ok=True)
            tmp = target.with_name(f".{target.name}.tmp")
            with open(tmp, "w", encoding="utf-8") as f:
                json.dump({"notes": notes, "tags": tags}, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except OSError as err:
            from ..errors import RecordingWriteError

            raise RecordingWriteError(
                f"cannot save the notes of {display_name(name)}: {err.strerror}"
            ) from None


def _doc(row: dict[str, object], notes: str, tags: list[str]) -> str:
    """A row as the JSON object the API lists (non-finite numbers as null)."""
    out = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
           for k, v in row.items() if k not in ("notes", "tags")}  # fmt: skip
    out["notes"], out["tags"] = notes, tags
    return json.dumps(out, separators=(",", ":"), allow_nan=False)


def _checked_notes(notes: object) -> str:
    if not isinstance(notes, str) or len(notes) > NOTES_MAX:
        raise InvalidParameter("notes", notes, f"text of at most {NOTES_MAX} characters")
    return notes


def _checked_tags(tags: object) -> list[str]:
    if not isinstance(tags, list) or len(tags) > TAGS_MAX:
        raise InvalidParameter("tags", tags, f"a list of at most {TAGS_MAX} tags")
    out: list[str] = []
    for tag in tags:
        if not isinstance(tag, str) or not TAG_RULE.match(tag):
            raise InvalidParameter(
                "tags", tag, "tags of 1-40 letters, digits, spaces or _ . + - (starting with "
                "a letter or digit)",
            )  # fmt: skip
        if tag not in out:
            out.append(tag)
    return out
