"""The experience store: one SQLite row per finished optimizer run plus a ``.npz`` trajectory (docs/design.md §7).

Layout of a cache directory::

    DIR/runs-v{STORE_SCHEMA}.sqlite    the run table (WAL mode; only the driver process writes)
    DIR/artifacts/ab/<run key>.npz     final trajectories, content-addressed by run key
    DIR/quarantine/                    everything found damaged, set aside (never deleted)

Guarantees
----------
* A row is committed only after its artifact is fully on disk (temp file, fsync, ``os.replace``),
  so a killed driver leaves either a complete run or nothing: a restart recomputes only what is missing.
  When the workers share the driver's files, the worker that computed a run writes its artifact
  (:class:`ArtifactWriter`: temp file hard-linked to the final name, file and directory fsynced in
  a background thread) and reports it durable with a later result; only then does the driver,
  having checked the file against its checksum, commit the row (``Store.commit(durable=True)``).
  An artifact the worker could not place or never reported durable is written by the driver from
  the bytes sent with the result. An artifact without a row (a driver killed in between) is never
  read, and is replaced when the run is computed again.
* Every read verifies the artifact against the SHA-256 in its row and loads it with
  ``allow_pickle=False``. A truncated, altered, missing or pickled artifact is moved to
  ``quarantine/`` with its row (as JSON), the row is dropped, and the run counts as missing.
* An unreadable database file is moved to ``quarantine/`` with a warning naming it; a fresh one starts.
* Several processes may share one directory: writes take SQLite's write lock (``BEGIN IMMEDIATE``,
  long ``busy_timeout``) and the first row stored for a key wins (each key is stored once).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import math
import os
import sqlite3
import sys
import time
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.errors import HarnessError

if TYPE_CHECKING:
    from typing_extensions import Self

log = logging.getLogger("harness.store")

#: Version of the row/artifact layout; part of every run key, so a change never reuses old rows.
STORE_SCHEMA = 1

#: The run table's columns, in order (the contract of ``runs.csv``).
RUN_COLUMNS: tuple[str, ...] = (
    "run_key", "situation_id", "situation_key", "split", "yaw_index", "yaw", "final_yaw", "goal_q",
    "cost", "cost_prior", "cost_obstacle", "status", "iterations", "wall_s", "collision_free",
    "artifact", "checksum", "error", "optimizer", "optimizer_version", "init",
)
_REAL = {"yaw", "final_yaw", "cost", "cost_prior", "cost_obstacle", "wall_s"}
_INT = {"yaw_index", "iterations"}
_BOOL = {"collision_free"}
_SQL_TYPE = {c: "REAL" if c in _REAL else "INTEGER" if c in _INT | _BOOL else "TEXT" for c in RUN_COLUMNS}

#: Statuses that say something about the environment, not the run: never stored, retried next time.
TRANSIENT_STATUSES = frozenset({"crashed", "timeout"})
#: Statuses whose row must carry a trajectory artifact.
_NEEDS_ARTIFACT = frozenset({"converged", "max_iterations"})
_ARRAY_NAME = "trajectory"
_HISTORY_NAME = "cost_history"  # optional: the optimizer's cost per iteration (OMPL progress data)
BUSY_TIMEOUT_S = 120.0


class StoreError(HarnessError):
    """The store cannot be used or an artifact that must exist is damaged; the message names the file."""


def default_cache_dir() -> Path:
    """``$HARNESS_CACHE``, else the platform's user cache directory + ``goalset-harness``.

    Linux/BSD: ``$XDG_CACHE_HOME`` or ``~/.cache``; macOS: ``~/Library/Caches``; Windows:
    ``%LOCALAPPDATA%``.
    """
    env = os.environ.get("HARNESS_CACHE", "").strip()
    if env:
        return Path(env).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "goalset-harness"


def trajectory_npz_bytes(trajectory: np.ndarray, cost_history: np.ndarray | None = None) -> bytes:
    """Serialise a trajectory (and the optimizer's cost per iteration, when it kept one) as
    ``.npz`` bytes that depend on the arrays only.

    ``np.savez`` stamps the current time into the zip headers; fixing it makes the file (and its
    checksum) identical across processes, so two drivers computing the same run agree byte for byte.
    """
    arrays = {_ARRAY_NAME: np.ascontiguousarray(trajectory, dtype=np.float64)}
    if cost_history is not None:
        arrays[_HISTORY_NAME] = np.ascontiguousarray(cost_history, dtype=np.float64).reshape(-1)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w") as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    return buf.getvalue()


def _load_npz_bytes(data: bytes, array: str = _ARRAY_NAME) -> np.ndarray | None:
    """Parse artifact bytes; raises ``ValueError`` for anything but one 2-D float64 trajectory
    (optionally beside a 1-D cost history). ``array=_HISTORY_NAME`` returns the history (or None)."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            if list(npz.files) not in ([_ARRAY_NAME], [_ARRAY_NAME, _HISTORY_NAME]):
                raise ValueError(f"expected one array {_ARRAY_NAME!r} (and {_HISTORY_NAME!r}), found {npz.files}")
            if array == _HISTORY_NAME:
                return npz[_HISTORY_NAME] if _HISTORY_NAME in npz.files else None
            arr = npz[_ARRAY_NAME]
    except (OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ValueError(f"unreadable npz: {type(exc).__name__}: {exc}") from None
    if arr.dtype != np.float64 or arr.ndim != 2:
        raise ValueError(f"expected a 2-D float64 array, found {arr.dtype} with shape {arr.shape}")
    return arr


def _fsync_dir(path: str | Path) -> None:
    if os.name == "nt":  # directories cannot be opened for fsync on Windows
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path: str, data: bytes, made_dirs: set[str]) -> str:
    """Write ``data`` to a temp file next to ``path`` and fsync it; return the temp path."""
    parent = os.path.dirname(path)
    if parent not in made_dirs:
        os.makedirs(parent, exist_ok=True)
        made_dirs.add(parent)
    tmp = os.path.join(parent, f".{os.path.basename(path)}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)
    return tmp


def artifact_relpath(key: str) -> str:
    """Where the artifact of run ``key`` lives, relative to the store's directory."""
    return f"artifacts/{key[:2]}/{key}.npz"


@dataclass(frozen=True)
class Artifact:
    """A run's artifact as a worker sends it to the driver (:class:`ArtifactWriter`).

    ``data`` are the file's bytes, so the driver can always write the file itself. ``staged``: the
    worker named the file at its final name and its thread is syncing it; a later result of the
    same process says whether that worked (:meth:`ArtifactWriter.settled`), and only if it did
    may the driver commit the row without writing the file (:meth:`Store.commit` with
    ``durable=True``).
    """

    path: str       # relative to the store directory (the row's ``artifact``)
    checksum: str   # SHA-256 hex of ``data`` (the row's ``checksum``)
    data: bytes
    staged: bool = False


class ArtifactWriter:
    """Writes run artifacts from a worker process, the file work in a background thread
    (docs/design.md §7; issue 19 item 3).

    :meth:`write` serialises and hashes the trajectory, writes a temp file and hard-links it to the
    final name, which succeeds only if no file has that name (a file another run's row vouches
    for is never replaced here; then the driver writes it), and hands the file and its directory
    to the thread to fsync, so the run's result goes back without waiting for the disk.
    :meth:`settled` reports, with a later result of the same process, which artifacts are on disk
    for good. The fsyncs' latency (milliseconds on a busy disk) thus overlaps the next run instead
    of stalling this worker or the driver, and their CPU is spent in parallel in the workers. One
    writer per process (:meth:`for_process`).
    """

    _instance: ArtifactWriter | None = None
    _instance_pid = -1
    MAX_BEHIND = 2  # artifacts waiting for their fsyncs before a run waits for the thread

    def __init__(self):
        import queue
        import threading

        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._done: list[tuple[str, str, bool]] = []  # (directory, key, durable at its final name)
        self._lock = threading.Lock()
        self._made_dirs: set[str] = set()
        self._thread = threading.Thread(target=self._sync_loop, name="harness-artifact-fsync", daemon=True)
        self._thread.start()

    @classmethod
    def for_process(cls) -> ArtifactWriter:
        if cls._instance is None or cls._instance_pid != os.getpid():
            cls._instance, cls._instance_pid = cls(), os.getpid()
        return cls._instance

    def write(self, directory: str, key: str, trajectory: np.ndarray,
              cost_history: np.ndarray | None = None) -> Artifact:
        """Write the artifact's file and name it; its fsyncs are left to the thread."""
        data = trajectory_npz_bytes(trajectory, cost_history)
        artifact = Artifact(artifact_relpath(key), hashlib.sha256(data).hexdigest(), data)
        if os.name == "nt":  # an open file cannot be unlinked there: the driver writes it
            return artifact
        final = os.path.join(directory, artifact.path)
        parent = os.path.dirname(final)
        try:
            if parent not in self._made_dirs:
                os.makedirs(parent, exist_ok=True)
                self._made_dirs.add(parent)
            tmp = os.path.join(parent, f".{key}.npz.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o644)
        except OSError:
            return artifact  # the driver writes it
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.link(tmp, final)  # FileExistsError when the name is taken: the driver writes it
            dir_fd = os.open(parent, os.O_RDONLY)
        except OSError:
            os.close(fd)
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            return artifact
        os.unlink(tmp)
        # the thread needs the interpreter lock after each system call, and a run holds it for
        # milliseconds at a time: when it falls behind, this run waits (releasing the lock) for it
        while self._jobs.qsize() >= self.MAX_BEHIND:
            time.sleep(0.0005)
        self._jobs.put((directory, key, fd, dir_fd))
        return Artifact(artifact.path, artifact.checksum, data, staged=True)

    def _sync_loop(self) -> None:
        while True:
            directory, key, fd, dir_fd = self._jobs.get()
            try:
                os.fsync(fd)  # the named file's bytes, then the directory entry naming it
                os.fsync(dir_fd)
                placed = True
            except OSError:  # the disk refused: the driver writes the file itself
                placed = False
            finally:
                os.close(fd)
                os.close(dir_fd)
            with self._lock:
                self._done.append((directory, key, placed))

    def settled(self, directory: str) -> tuple[tuple[str, bool], ...]:
        """``(key, durable)`` of the artifacts under ``directory`` the thread finished since the
        last call: ``durable`` if at the final name and synced, else left to the driver."""
        with self._lock:
            done, self._done = self._done, []
        return tuple((key, placed) for d, key, placed in done if d == directory)


def _to_sql(column: str, value: Any) -> Any:
    if value is None:
        return None
    if column in _REAL:
        return float(value)  # NaN becomes NULL in SQLite; read back as NaN
    if column in _BOOL:
        return int(bool(value))
    if column in _INT:
        return int(value)
    return str(value)


def _from_sql(column: str, value: Any) -> Any:
    if column in _REAL:
        return math.nan if value is None else float(value)
    if column in _BOOL:
        return bool(value) if value is not None else False
    if column in _INT:
        return int(value) if value is not None else -1
    return "" if value is None else value


class Store:
    """Run rows in SQLite and trajectories as ``.npz`` files under one directory (see module docs).

    Use :meth:`open`; a ``Store`` is used from one thread of the driver process.
    """

    def __init__(self, directory: Path, connection: sqlite3.Connection):
        self.directory = directory
        self.db_path = directory / f"runs-v{STORE_SCHEMA}.sqlite"
        self.quarantine_dir = directory / "quarantine"
        self.quarantined: list[Path] = []  # what this store set aside since it was opened
        self._db = connection
        self._dir_str = str(directory)
        self._made_dirs: set[str] = set()
        names, marks = ", ".join(RUN_COLUMNS), ", ".join("?" for _ in RUN_COLUMNS)
        self._insert_sql = {
            mode: f"INSERT OR {mode.upper()} INTO runs ({names}, created) VALUES ({marks}, ?)"
            for mode in ("ignore", "replace")
        }

    # -- opening -----------------------------------------------------------------------------
    @classmethod
    def open(cls, directory: str | Path) -> Store:
        """Open (creating if needed) the store in ``directory``; a corrupt database is set aside."""
        directory = Path(directory).expanduser()
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"cannot create the cache directory {directory}: {exc}") from None
        db_path = directory / f"runs-v{STORE_SCHEMA}.sqlite"
        try:
            connection = cls._connect(db_path)
        except sqlite3.DatabaseError as exc:
            moved = cls._quarantine_database(directory, db_path, exc)
            log.warning(
                "cache database %s is corrupt (%s); moved it to %s; the runs it held will be recomputed",
                db_path, exc, moved,
            )
            try:
                connection = cls._connect(db_path)
            except sqlite3.DatabaseError as exc2:
                raise StoreError(f"cannot create a cache database at {db_path}: {exc2}") from None
            store = cls(directory, connection)
            store.quarantined.append(moved)
            return store
        return cls(directory, connection)

    @staticmethod
    def _connect(db_path: Path) -> sqlite3.Connection:
        # isolation_level=None: autocommit, so every read sees what other drivers committed and
        # transactions are explicit (BEGIN IMMEDIATE) where they matter.
        con = sqlite3.connect(db_path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
        try:
            con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            status = con.execute("PRAGMA quick_check").fetchone()[0]
            if status != "ok":
                raise sqlite3.DatabaseError(f"integrity check failed: {status}")
            con.execute("PRAGMA journal_mode = WAL")
            # NORMAL in WAL mode: a committed row survives a killed process; only an OS crash or
            # power loss can roll back the last commits (never corrupt the file).
            con.execute("PRAGMA synchronous = NORMAL")
            columns = ", ".join(
                f"{c} {_SQL_TYPE[c]}{' PRIMARY KEY' if c == 'run_key' else ''}" for c in RUN_COLUMNS
            )
            con.execute(f"CREATE TABLE IF NOT EXISTS runs ({columns}, created REAL)")
            con.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            con.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(STORE_SCHEMA),))
            have = [r[1] for r in con.execute("PRAGMA table_info(runs)")]
            if have[: len(RUN_COLUMNS)] != list(RUN_COLUMNS):
                raise sqlite3.DatabaseError(f"unexpected runs table columns {have}")
        except BaseException:
            con.close()
            raise
        return con

    @staticmethod
    def _quarantine_database(directory: Path, db_path: Path, exc: Exception) -> Path:
        qdir = directory / "quarantine"
        qdir.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
        target = qdir / f"{db_path.name}.{stamp}.{uuid.uuid4().hex[:6]}.corrupt"
        for suffix in ("", "-wal", "-shm"):
            src = Path(f"{db_path}{suffix}")
            if src.exists():
                os.replace(src, Path(f"{target}{suffix}"))
        (Path(f"{target}.reason.txt")).write_text(f"{type(exc).__name__}: {exc}\n")
        return target

    def close(self) -> None:
        try:
            self._db.close()
        except sqlite3.Error:
            pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- reading -----------------------------------------------------------------------------
    def _select(self, key: str) -> dict | None:
        cur = self._db.execute(f"SELECT {', '.join(RUN_COLUMNS)} FROM runs WHERE run_key = ?", (key,))
        rec = cur.fetchone()
        if rec is None:
            return None
        return {c: _from_sql(c, v) for c, v in zip(RUN_COLUMNS, rec)}

    def artifact_path(self, key: str) -> Path:
        return self.directory / "artifacts" / key[:2] / f"{key}.npz"

    def _check_artifact(self, row: dict) -> tuple[np.ndarray | None, str]:
        """(trajectory, "") if the row's artifact is sound, else (None, reason)."""
        if not row["artifact"]:
            if row["status"] in _NEEDS_ARTIFACT:
                return None, "missing-artifact"
            return None, ""
        path = self.directory / row["artifact"]
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None, "missing-artifact"
        except OSError as exc:
            return None, f"unreadable-artifact ({exc})"
        if hashlib.sha256(data).hexdigest() != row["checksum"]:
            return None, "checksum-mismatch"
        try:
            return _load_npz_bytes(data), ""
        except ValueError as exc:
            return None, f"invalid-artifact ({exc})"

    def get(self, key: str) -> dict | None:
        """The stored row of ``key`` with its artifact verified, or ``None`` (missing or set aside)."""
        row = self._select(key)
        if row is None:
            return None
        _, problem = self._check_artifact(row)
        if problem:
            self._quarantine_run(row, problem)
            return None
        return row

    def load_trajectory(self, key: str) -> np.ndarray:
        """The verified final trajectory (T, n) of a stored run.

        Raises
        ------
        StoreError
            The run is not stored, has no trajectory, or its artifact is damaged (then set aside).
        """
        row = self._select(key)
        if row is None:
            raise StoreError(f"run {key} is not in the store {self.db_path}")
        traj, problem = self._check_artifact(row)
        if problem:
            moved = self._quarantine_run(row, problem)
            raise StoreError(
                f"the trajectory artifact {self.directory / row['artifact']} of run {key} is damaged "
                f"({problem}); it was moved to {moved} and the run must be recomputed"
            )
        if traj is None:
            raise StoreError(f"run {key} (status {row['status']}) has no trajectory")
        return traj

    def load_cost_history(self, key: str) -> np.ndarray | None:
        """The optimizer's cost per iteration of a stored run, or ``None`` when the run has no
        artifact or was stored without one (an optimizer that keeps none, or an older cache)."""
        row = self._select(key)
        if row is None or not row["artifact"]:
            return None
        try:
            data = (self.directory / row["artifact"]).read_bytes()
            if hashlib.sha256(data).hexdigest() != row["checksum"]:
                return None  # load_trajectory sets a damaged artifact aside; here it is only absent
            return _load_npz_bytes(data, _HISTORY_NAME)
        except (OSError, ValueError):
            return None

    def __contains__(self, key: str) -> bool:
        return self._select(key) is not None

    def __len__(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def keys(self) -> list[str]:
        return [r[0] for r in self._db.execute("SELECT run_key FROM runs ORDER BY run_key")]

    def read(self, key: str) -> tuple[dict, np.ndarray | None, np.ndarray | None]:
        """The stored row of ``key``, its verified trajectory and cost history (``None`` where the
        run has none), leaving everything in place (``harness merge`` reads other caches with it).

        Raises
        ------
        StoreError
            The run is not stored, or its artifact is missing or damaged (the message says which).
        """
        row = self._select(key)
        if row is None:
            raise StoreError(f"run {key} is not in the store {self.db_path}")
        traj, problem = self._check_artifact(row)
        if problem:
            raise StoreError(f"run {key} in {self.db_path}: {problem} artifact {self.directory / row['artifact']}")
        history = None
        if traj is not None:  # verified just now: the history comes from the same bytes
            history = _load_npz_bytes((self.directory / row["artifact"]).read_bytes(), _HISTORY_NAME)
        return row, traj, history

    def put(self, row: dict, trajectory: np.ndarray | None) -> None:
        """Store a finished run; the first row stored for a key wins (see :meth:`commit`)."""
        self.commit(row, trajectory)

    def commit(self, row: dict, trajectory: np.ndarray | None, replace: bool = False,
               cost_history: np.ndarray | None = None, artifact: Artifact | None = None,
               durable: bool = False) -> dict:
        """Store a finished run and return the row now in the store for its key.

        The artifact goes to disk (temp file, fsync, rename) inside the write transaction, before
        the row commits. Unless ``replace``, a key another process stored first is left untouched
        and that process's row is returned. Rows with a transient status (crashed, timeout) are
        not stored: they are retried next time.

        ``artifact`` (from an :class:`ArtifactWriter` in a worker) replaces ``trajectory``: its bytes
        are written as above, unless ``durable`` (the worker reported the file durable at its final
        name): then the driver reads the file back, checks it against the checksum and commits
        the row in one statement, and writes the bytes itself only if that check fails.
        """
        missing = [c for c in RUN_COLUMNS if c not in row and c not in ("artifact", "checksum")]
        if missing:
            raise ValueError(f"run row lacks columns {missing}")
        row = {c: row.get(c, "") for c in RUN_COLUMNS}
        key = row["run_key"]
        if row["status"] in TRANSIENT_STATUSES:
            return row
        if trajectory is not None and artifact is not None:
            raise ValueError(f"run {key}: give its trajectory or its artifact, not both")
        if trajectory is None and artifact is None and row["status"] in _NEEDS_ARTIFACT:
            raise ValueError(f"run {key}: status {row['status']!r} needs its trajectory")
        tmp = final = None
        if trajectory is not None:
            data = trajectory_npz_bytes(trajectory, cost_history)
            row["artifact"] = artifact_relpath(key)
            row["checksum"] = hashlib.sha256(data).hexdigest()
            final = os.path.join(self._dir_str, row["artifact"])
            tmp = _write_atomic(final, data, self._made_dirs)
        elif artifact is not None:
            if artifact.path != artifact_relpath(key):
                raise ValueError(f"run {key}: artifact {artifact.path!r} is not {artifact_relpath(key)!r}")
            row["artifact"], row["checksum"] = artifact.path, artifact.checksum
            final = os.path.join(self._dir_str, artifact.path)
            if durable and self._holds(final, artifact.checksum):
                return self._commit_durable(row, replace)
            tmp = _write_atomic(final, artifact.data, self._made_dirs)
        else:
            row["artifact"], row["checksum"] = "", ""
        values = [_to_sql(c, row[c]) for c in RUN_COLUMNS] + [time.time()]
        try:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                # the write lock is held from here to COMMIT: no other driver can interleave
                cur = self._db.execute(self._insert_sql["replace" if replace else "ignore"], values)
                if cur.rowcount == 0:  # another driver stored this key first: keep its run
                    self._db.execute("ROLLBACK")
                    existing = self._select(key)
                    if existing is not None:
                        return existing
                    raise StoreError(f"run {key} was neither stored nor found in {self.db_path}")
                if tmp is not None:
                    os.replace(tmp, final)  # before COMMIT: a committed row always has its file
                    tmp = None
                    _fsync_dir(os.path.dirname(final))
                self._db.execute("COMMIT")
            except BaseException:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise
        finally:
            if tmp is not None:
                os.unlink(tmp)
        return {c: _from_sql(c, v) for c, v in zip(RUN_COLUMNS, values)}

    @staticmethod
    def _holds(path: str, checksum: str) -> bool:
        """The file at ``path`` has SHA-256 ``checksum`` (a few microseconds for a trajectory)."""
        try:
            with open(path, "rb") as f:
                return hashlib.sha256(f.read()).hexdigest() == checksum
        except OSError:
            return False

    def _commit_durable(self, row: dict, replace: bool) -> dict:
        """Commit the row of an artifact already durable at its final name: one INSERT."""
        values = [_to_sql(c, row[c]) for c in RUN_COLUMNS] + [time.time()]
        # one statement is one transaction (autocommit): the row commits after its durable file
        cur = self._db.execute(self._insert_sql["replace" if replace else "ignore"], values)
        if cur.rowcount == 0:  # another driver stored this key first: keep its run
            existing = self._select(row["run_key"])
            if existing is not None:
                return existing
            raise StoreError(f"run {row['run_key']} was neither stored nor found in {self.db_path}")
        return {c: _from_sql(c, v) for c, v in zip(RUN_COLUMNS, values)}

    # -- quarantine --------------------------------------------------------------------------
    def _quarantine_run(self, row: dict, reason: str) -> Path:
        """Move a damaged run's artifact and row to ``quarantine/``, drop the row, log it."""
        self.quarantine_dir.mkdir(parents=True, exist_ok=True)
        key = row["run_key"]
        tag = reason.split(" ")[0]
        stamp = f"{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}.{uuid.uuid4().hex[:6]}"
        base = self.quarantine_dir / f"{key}.{tag}.{stamp}"
        src = self.directory / row["artifact"] if row["artifact"] else None
        moved = base.with_name(base.name + ".row.json")
        if src is not None and src.exists():
            moved = base.with_name(base.name + ".npz")
            os.replace(src, moved)
        base.with_name(base.name + ".row.json").write_text(json.dumps({"reason": reason, "row": row}, indent=1))
        # only the row that was checked: another driver may have stored a sound one meanwhile
        self._db.execute("DELETE FROM runs WHERE run_key = ? AND checksum = ?", (key, row["checksum"]))
        log.warning(
            "run %s: %s artifact %s; set aside in %s, the run will be recomputed",
            key[:12], reason, src or "(none)", moved,
        )
        self.quarantined.append(moved)
        return moved


_READERS: dict[str, Store] = {}  # per process: cache directory -> the store StoredTrajectories reads


class StoredTrajectories:
    """``trajectory(run_key)`` of a :class:`~harness.api.GoalTable` that can travel to a worker
    process (issue 19 item 3: the methods stage's fits run through the executor).

    It holds only the cache directory; each process opens the store once, on first use, and reads
    from it (SQLite lets readers share the file with the driver's writer). A worker on another
    machine cannot read the driver's cache: the methods stage runs there only when the executor says
    its workers share this machine's files (``Executor.reads_driver_files``).
    """

    def __init__(self, directory: str | Path):
        self.directory = str(Path(directory).expanduser())

    def __call__(self, key: str) -> np.ndarray:
        store = _READERS.get(self.directory)
        if store is None:
            store = _READERS[self.directory] = Store.open(self.directory)
        return store.load_trajectory(key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, StoredTrajectories) and other.directory == self.directory

    def __hash__(self) -> int:
        return hash(self.directory)

    def __repr__(self) -> str:
        return f"StoredTrajectories({self.directory!r})"
