"""Where a run's trials persist: the embedded journal file, or any optuna storage URL.

The embedded default is an optuna journal file ``<run_dir>/study.journal``, written by
:class:`BatchedJournalFileBackend`: the same line format and the same lock file as optuna's
``JournalFileBackend`` (so ``optuna.load_study(storage=JournalStorage(JournalFileBackend(p)))``
and the optuna dashboard read it), except that inside ``with backend.batch():`` the logs are
collected in memory and written in **one** append — one lock, one ``write``, one ``fsync`` per
generation instead of one per operation. optuna's own backend re-reads the file from its start
when asked for a log number it has not seen; this one keeps the byte offset of every line it
wrote, so reading after a batch costs nothing.

Storage "URLs" understood by :func:`open_storage`:

* ``journal:<path>`` — a journal file (our convention; optuna has no URL scheme for journals);
* anything else (``sqlite:///x.db``, ``postgresql://…``, ``mysql://…``) — ``RDBStorage(url)``.

Crash safety. A hard kill (``kill -9``) can leave three traces, all handled by
:func:`prepare_journal` when a run resumes (under the run-folder lock, so no other runner is
writing): a partial last line (the kill cut a batch write; the complete lines before it are
whole trials and stay, the partial line is truncated away), and a stale ``study.journal.lock``
symlink (optuna would wait its 30 s grace period; we remove it). Trials are never RUNNING in
the persistent storage with the runner's design (a trial is written once, finished), but
trials left RUNNING by other writers are handled by the runner.

One runner per run folder: :class:`RunFolderLock` holds an exclusive ``flock`` on the folder
itself (released by the kernel when the process dies, so a kill leaves no stale lock).

Several writers (:mod:`exodesign.optimize.workers`): :class:`SharedStore` commits a generation of
finished trials atomically with respect to a trial budget — journal: under
:class:`SharedJournalLock` (an ``flock`` on the journal + optuna's symlink lock, so a killed
writer's lock is broken at once) inside :meth:`BatchedJournalFileBackend.locked_batch`, one append;
RDB: one transaction holding the study row lock, rows bulk-written in optuna's schema (``COPY`` on
PostgreSQL), retried without ever storing a generation twice. A damaged journal line raises
:class:`JournalCorruptError` (a :class:`StorageError` naming line and byte); :func:`salvage_journal`
(``python -m exodesign.optimize.storage salvage PATH``) keeps every readable record. A writer that
cannot append (disk full, no permission) cuts its partial write back out and raises
:class:`StorageError`. See ``docs/workers.md``.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import json
import logging
import os
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import unquote, unquote_plus

import optuna
from optuna.storages import BaseStorage, JournalStorage
from optuna.storages.journal import BaseJournalBackend, JournalFileSymlinkLock

from ..errors import ExodesignError
from ..files import atomic_write, write_text

logger = logging.getLogger("exodesign.optimize")

from .optuna_private import journal_append_trials, rdb_models, rdb_session
from .journal import WORKER_ID

JOURNAL_NAME = "study.journal"
RUN_JSON = "run.json"
JOURNAL_PREFIX = "journal:"
#: A journal lock older than this while we hold the run-folder lock is stale [s]. optuna holds it
#: for the milliseconds of one append.
STALE_LOCK_AGE_S = 2.0


class StorageError(ExodesignError):
    """A run folder or storage that cannot be used as asked (busy, exists, missing, changed)."""


# ---- the batched journal backend ---------------------------------------------------------------
class BatchedJournalFileBackend(BaseJournalBackend):
    """optuna journal file backend that can write a whole generation in one append.

    File format, lock (``JournalFileSymlinkLock`` on ``<path>.lock``) and reading semantics
    (a last line without a newline is ignored) follow ``optuna.storages.journal.JournalFileBackend``
    of optuna 5.1, so either backend reads what the other wrote.

    Inside :meth:`batch` ``append_logs`` only buffers and ``read_logs`` serves the buffered logs
    after the file's, so the ``JournalStorage`` above sees its own writes; leaving the block
    writes everything at once and fsyncs. The batch assumes this process is the only writer
    meanwhile (the runner holds the run-folder lock).
    """

    def __init__(self, file_path, lock_obj=None):
        self._file_path = str(file_path)
        self._lock = lock_obj or JournalFileSymlinkLock(self._file_path)
        if not os.path.exists(self._file_path):
            open(self._file_path, "ab").close()
        self._offsets: dict[int, int] = {0: 0}   # log number → byte offset of its line
        self._n_lines = 0                        # complete lines known (max key of _offsets)
        self._buffer: list[dict] | None = None
        self._buffer_base = 0
        self.n_appends = 0                       # physical appends (one fsync each)
        self.notes: list[str] = []               # repairs done while writing (partial tails)
        self._poisoned: str | None = None        # a batch the storage above already replayed was not written
        self.last_decoded = 0                    # the line (0-based) of the last record handed to the replay

    @property
    def file_path(self) -> str:
        return self._file_path

    def offset_of(self, line: int) -> int:
        """The byte offset of a (0-based) line read so far."""
        return self._offsets.get(line, 0)

    # reading ------------------------------------------------------------------------------
    def _read_file(self, log_number_from: int, decode: bool = True) -> Iterator[dict[str, Any]]:
        with open(self._file_path, "rb") as f:
            remaining = os.fstat(f.fileno()).st_size
            start = min(log_number_from, self._n_lines)
            f.seek(self._offsets[start])
            remaining -= self._offsets[start]
            for number, line in enumerate(f, start=start):
                remaining -= len(line)
                if remaining < 0 or not line.endswith(b"\n"):
                    break          # a line being written (or cut by a kill): not a log yet
                if number + 1 > self._n_lines:
                    self._offsets[number + 1] = self._offsets[number] + len(line)
                    self._n_lines = number + 1
                if decode and number >= log_number_from:
                    try:
                        log = json.loads(line)
                    except ValueError as e:
                        raise JournalCorruptError(self._file_path, number, self._offsets[number], e) from None
                    problem = journal_record_problem(log)
                    if problem is not None:
                        raise JournalCorruptError(self._file_path, number, self._offsets[number], problem)
                    self.last_decoded = number
                    yield log

    def _catch_up(self) -> None:
        """Learn the offsets of lines other writers appended (nothing decoded)."""
        for _ in self._read_file(self._n_lines, decode=False):
            pass

    def _check_usable(self) -> None:
        if self._poisoned:
            raise StorageError(f"{self._file_path}: {self._poisoned}; reopen the storage")

    def read_logs(self, log_number_from: int) -> Iterator[dict[str, Any]]:
        self._check_usable()
        if self._buffer is None:
            yield from self._read_file(log_number_from)
            return
        if log_number_from < self._buffer_base:
            yield from self._read_file(log_number_from)
            yield from self._buffer
        else:
            yield from self._buffer[log_number_from - self._buffer_base:]

    # writing ------------------------------------------------------------------------------
    def append_logs(self, logs: list[dict[str, Any]]) -> None:
        self._check_usable()
        if self._buffer is not None:
            self._buffer.extend(logs)
            return
        self._write(logs)

    def _write(self, logs: list[dict[str, Any]], *, locked: bool = False) -> None:
        if not logs:
            return
        lines = [(json.dumps(log, separators=(",", ":")) + "\n").encode("utf-8") for log in logs]
        if not locked:
            self._lock.acquire()
        try:
            self._catch_up()
            self._append_locked(b"".join(lines), len(lines))
        except BaseException:
            if not locked:
                self._release_lock(failing=True)
            raise
        if not locked:
            self._release_lock()
        self.n_appends += 1

    def _release_lock(self, failing: bool = False) -> None:
        """Release the journal lock. optuna's lock turns the OSError of a lock it cannot remove
        (the run folder turned read-only, say) into a RuntimeError: here it is an OSError naming
        the lock file again, so the run ends with its one-line "cannot write" error; while another
        error ends the locked block (``failing``), that error is the one raised."""
        try:
            self._lock.release()
        except RuntimeError:
            if failing:
                return
            folder = os.path.dirname(os.path.abspath(self._file_path)) or "."
            try:
                read_only = bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
            except OSError:
                read_only = False
            code = errno.EROFS if read_only else (errno.EACCES if not os.access(folder, os.W_OK) else errno.EIO)
            raise OSError(code, f"{os.strerror(code)} (the journal lock could not be removed)",
                          self._file_path + ".lock") from None

    def _append_locked(self, data: bytes, n_lines: int) -> None:
        """Append whole lines (the caller holds the journal lock): one ``write`` and one ``fsync``.

        A partial last line can only be a write cut by a killed writer (a live one would hold the
        lock): it is truncated first — else our first line would be glued to it and the journal
        would become unreadable. If the append fails (disk full, file-size limit, I/O error), the
        file is cut back to its size before the append, so no partial record of ours stays, and
        :class:`StorageError` says what was not stored.
        """
        dropped = repair_journal_tail(self._file_path)   # we hold the journal lock
        if dropped:
            msg = (f"{self._file_path}: dropped a partial last record of {dropped} bytes before appending "
                   "(a write cut by a killed writer; every complete record is kept)")
            logger.warning(msg)
            self.notes.append(msg)
        # unbuffered: a failed write leaves nothing in a buffer that truncate() or close() would
        # flush again (a partial record at the end of the file)
        with open(self._file_path, "ab", buffering=0) as f:
            start = f.seek(0, os.SEEK_END)
            try:
                view = memoryview(data)
                while view:
                    n = f.write(view)
                    if not n:
                        raise OSError(errno.EIO, "short write")
                    view = view[n:]
                os.fsync(f.fileno())
            except OSError as e:
                undone = True
                try:
                    os.ftruncate(f.fileno(), start)
                    os.fsync(f.fileno())
                except OSError:
                    undone = False
                raise StorageError(
                    f"{self._file_path}: cannot append {n_lines} record(s) ({_errno_name(e)}: "
                    f"{e.strerror or e}); they are NOT stored"
                    + ("" if undone else " (a partial record may remain at the end of the file: readers ignore it "
                                         "and the next writer or --resume removes it)")
                    + "; every record written before is intact — free space / fix permissions, then resume"
                ) from None
        if self._offsets[self._n_lines] == start:    # the file ended with our last known line
            pos = start
            for line in data.splitlines(keepends=True):
                pos += len(line)
                self._n_lines += 1
                self._offsets[self._n_lines] = pos

    @contextlib.contextmanager
    def batch(self):
        """Collect every log written inside the block; write them in one append at its end.

        If the block raises, nothing is written (the generation was not finished)."""
        if self._buffer is not None:       # nested: the outer batch writes
            yield
            return
        with self._collect(locked=False):
            yield

    @contextlib.contextmanager
    def _collect(self, *, locked: bool):
        """Buffer the logs written inside the block (after the file's last complete line); write them
        at its end if it did not raise."""
        self._catch_up()
        self._buffer, self._buffer_base = [], self._n_lines
        ok = False
        try:
            yield
            ok = True
        finally:
            buffer, self._buffer = self._buffer, None
            self._finish_batch(buffer, ok, locked=locked)

    def _finish_batch(self, buffer, ok: bool, *, locked: bool) -> None:
        """Write a batch; if it is not written, the JournalStorage above has replayed logs the file
        will never hold — every later use of this backend raises (reopen the storage)."""
        try:
            if ok and buffer:
                self._write(buffer, locked=locked)
        except BaseException:
            self._poisoned = f"a batch of {len(buffer)} record(s) was not written"
            raise
        if not ok and buffer:
            self._poisoned = f"a batch of {len(buffer)} record(s) was abandoned"


    @property
    def n_lines(self) -> int:
        """Complete lines of the file known to this backend."""
        return self._n_lines

    @contextlib.contextmanager
    def locked(self):
        """Hold the journal lock (nothing buffered) for a read-check-append by
        :func:`append_trials` — atomic across processes like :meth:`locked_batch`."""
        if self._buffer is not None:
            raise RuntimeError("locked() inside a batch")
        self._lock.acquire()
        try:
            self._catch_up()
            yield
        except BaseException:
            self._release_lock(failing=True)
            raise
        self._release_lock()

    def append_locked(self, data: bytes, n_lines: int) -> None:
        """Append whole lines of ours (the caller holds the journal lock, see :meth:`locked`)."""
        self._check_usable()
        self._catch_up()
        self._append_locked(data, n_lines)
        self.n_appends += 1

    @contextlib.contextmanager
    def locked_batch(self):
        """Like :meth:`batch`, but the journal lock is held for the whole block.

        This is the multi-writer form: no other writer can append while the block runs, so what
        the ``JournalStorage`` above reads inside it (the file, then our buffered logs) is exactly
        what the file will hold after the append — a read-check-write (e.g. "how many trials are
        stored? then add at most budget − that many") is atomic across processes. Keep the block
        short (it excludes every other writer).
        """
        if self._buffer is not None:
            raise RuntimeError("locked_batch() inside a batch")
        self._lock.acquire()
        try:
            with self._collect(locked=True):
                yield
        except BaseException:
            self._release_lock(failing=True)
            raise
        self._release_lock()


class JournalCorruptError(StorageError):
    """A complete journal line that is not a journal record (the file was damaged)."""

    def __init__(self, path, index: int, offset: int, reason):
        self.path, self.index, self.offset = str(path), index, offset
        if index == 0:       # no journal at all (a text file), or its first record — the study's creation — lost
            super().__init__(
                f"{path}: line 1 (byte 0) is not a journal record ({reason}): not an optuna journal file, or one "
                "whose first record (the study's creation) is damaged, which no salvage recovers. Nothing was "
                "changed. Give another storage file, or restore this one from a backup")
            return
        super().__init__(
            f"{path}: line {index + 1} (byte {offset}) is not a journal record ({reason}): the file is damaged and "
            f"cannot be replayed past it. Nothing was changed. Recover with "
            f"`python -m exodesign.optimize.storage salvage {path}` (keeps every readable record, moves the "
            f"damaged file aside as {Path(path).name}.damaged-<time>), then resume")


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_iso_time(v) -> bool:
    from datetime import datetime

    if not isinstance(v, str):
        return False
    try:
        datetime.fromisoformat(v)
    except ValueError:
        return False
    return True


@functools.lru_cache(maxsize=4096)
def _distribution(js: str):
    """optuna's distribution of a JSON text, or None (cached: a run repeats the same few)."""
    from optuna.distributions import json_to_distribution

    try:
        return json_to_distribution(js)
    except Exception:  # noqa: BLE001 — not JSON, an unknown type, bad bounds
        return None


#: optuna's ``JournalOperation`` codes (``optuna/storages/journal/_storage.py``) → what their replay reads.
_STUDY_OPS = {1: (), 2: ("user_attr",), 3: ("system_attr",)}
_TRIAL_ATTR_OPS = {8: "user_attr", 9: "system_attr"}
_STATES = range(5)          # optuna.trial.TrialState: RUNNING, COMPLETE, PRUNED, FAIL, WAITING
_DIRECTIONS = range(3)      # optuna.study.StudyDirection: NOT_SET, MINIMIZE, MAXIMIZE


def _values_problem(log, key: str) -> str | None:
    v = log[key]
    if v is None or (isinstance(v, list) and all(x is None or _is_number(x) for x in v)):
        return None
    return f"'{key}' is not a list of numbers"


def _params_problem(log) -> str | None:
    dists = log.get("distributions", {})
    if not isinstance(dists, dict):
        return "'distributions' is not a mapping"
    parsed = {}
    for name, js in dists.items():
        d = _distribution(js) if isinstance(js, str) else None
        if d is None:
            return f"the distribution of {name!r} is not an optuna distribution"
        parsed[name] = d
    params = log.get("params", {})
    if not isinstance(params, dict):
        return "'params' is not a mapping"
    for name, value in params.items():
        d = parsed.get(name)
        if d is None:
            return f"parameter {name!r} has no distribution"
        if not _is_number(value):
            return f"parameter {name!r} is not a number"
        choices = getattr(d, "choices", None)
        if choices is not None and not (float(value).is_integer() and 0 <= value < len(choices)):
            return f"parameter {name!r} is not one of its {len(choices)} choices"
    return None


def journal_record_problem(log) -> str | None:
    """Why optuna's ``JournalStorage`` cannot replay this journal record, or None if it can.

    Checks every field the replay of its ``op_code`` reads (optuna 5's ``JournalOperation``:
    0 create study, 1 delete study, 2/3 study user/system attr, 4 create trial, 5 trial param,
    6 trial state and values, 7 intermediate value, 8/9 trial user/system attr, 10 discard
    trials) for presence and type — a line that is JSON but not a whole record (``{"op_code": 4}``)
    would otherwise end the replay in a ``KeyError``. Cheap: distributions are parsed once per text."""
    if not isinstance(log, dict):
        return "not a JSON object"
    op = log.get("op_code")
    if not isinstance(op, int) or isinstance(op, bool) or not 0 <= op <= 10:
        return "no op_code 0-10" if op is None else f"unknown op_code {op!r}"
    if op == 10:
        return None
    missing = [k for k in ("worker_id",) if not isinstance(log.get(k), str)]
    if op == 0:
        if not isinstance(log.get("study_name"), str):
            return "op_code 0 (create study) without a study_name"
        dirs = log.get("directions")
        if not isinstance(dirs, list) or not dirs or not all(_is_int(d) and d in _DIRECTIONS for d in dirs):
            return "op_code 0 (create study) without valid directions"
    elif op in _STUDY_OPS or op == 4:
        if not _is_int(log.get("study_id")):
            missing.append("study_id")
        for key in _STUDY_OPS.get(op, ()):
            if not (isinstance(log.get(key), dict) and len(log[key]) == 1):
                return f"op_code {op}: '{key}' is not a mapping of one attribute"
    else:
        if not _is_int(log.get("trial_id")):
            missing.append("trial_id")
    if missing:
        return f"op_code {op} record without {' and '.join(repr(k) for k in missing)}"
    if op == 4:
        if "datetime_start" not in log or not (log["datetime_start"] is None or _is_iso_time(log["datetime_start"])):
            return "op_code 4 (create trial) without a datetime_start (an ISO time or null)"
        if "datetime_complete" in log and not _is_iso_time(log["datetime_complete"]):
            return "op_code 4 (create trial): datetime_complete is not an ISO time"
        if "state" in log and not (_is_int(log["state"]) and log["state"] in _STATES):
            return "op_code 4 (create trial): unknown state"
        for key in ("user_attrs", "system_attrs", "intermediate_values"):
            if key in log and not isinstance(log[key], dict):
                return f"op_code 4 (create trial): '{key}' is not a mapping"
        for k in log.get("intermediate_values", {}):
            if not str(k).lstrip("-").isdigit():
                return "op_code 4 (create trial): an intermediate value's step is not an integer"
        if "values" in log and (problem := _values_problem(log, "values")):
            return f"op_code 4 (create trial): {problem}"
        if log.get("value") is not None and not _is_number(log["value"]):
            return "op_code 4 (create trial): 'value' is not a number"
        if (problem := _params_problem(log)) is not None:
            return f"op_code 4 (create trial): {problem}"
    elif op == 5:
        if not isinstance(log.get("param_name"), str) or not _is_number(log.get("param_value_internal")):
            return "op_code 5 (trial param) without a param_name and a numeric param_value_internal"
        if not isinstance(log.get("distribution"), str) or _distribution(log["distribution"]) is None:
            return "op_code 5 (trial param) without a valid distribution"
    elif op == 6:
        state = log.get("state")
        if not (_is_int(state) and state in _STATES):
            return "op_code 6 (trial state) without a valid state"
        if "values" not in log:
            return "op_code 6 (trial state) without values (a list or null)"
        if (problem := _values_problem(log, "values")) is not None:
            return f"op_code 6 (trial state): {problem}"
        if state == 0 and not _is_iso_time(log.get("datetime_start")):
            return "op_code 6 (trial state RUNNING) without a datetime_start"
        if state in (1, 2, 3) and not _is_iso_time(log.get("datetime_complete")):
            return "op_code 6 (trial state finished) without a datetime_complete"
    elif op == 7:
        if not _is_int(log.get("step")) or "intermediate_value" not in log:
            return "op_code 7 (intermediate value) without an integer step and an intermediate_value"
    elif op in _TRIAL_ATTR_OPS:
        key = _TRIAL_ATTR_OPS[op]
        if not (isinstance(log.get(key), dict) and len(log[key]) == 1):
            return f"op_code {op}: '{key}' is not a mapping of one attribute"
    return None


class SharedJournalLock:
    """The journal lock for several writers: an ``flock`` on the journal, plus optuna's symlink lock.

    optuna's ``JournalFileSymlinkLock`` (``<journal>.lock``) stays the lock every optuna writer
    honours; a writer killed while holding it leaves the symlink behind, and optuna would wait its
    30 s grace period before breaking it. Every exodesign writer takes an exclusive ``flock`` on
    the journal file first (the kernel drops it when the process dies) and keeps it while it holds
    the symlink, so a symlink found while we hold the ``flock`` was left by a killed exodesign
    writer — or belongs to a plain optuna writer, which holds it for milliseconds: it is removed
    once it is older than ``stale_after_s`` (logged, in :attr:`notes`).
    """

    def __init__(self, journal_path, stale_after_s: float = STALE_LOCK_AGE_S, warn_after_s: float = 10.0):
        self.path = str(journal_path)
        self.lock_file = self.path + ".lock"
        self.stale_after_s = stale_after_s
        self.warn_after_s = warn_after_s
        self.notes: list[str] = []
        self._fd: int | None = None
        self.grace_period = None   # optuna API compatibility

    def acquire(self) -> bool:
        fd = os.open(self.path, os.O_RDONLY | os.O_CREAT, 0o644)
        t0 = time.monotonic()
        warned = t0
        sleep = 0.0005
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() - warned > self.warn_after_s:
                        logger.warning("%s: waiting for another writer's journal lock for %.0f s", self.path,
                                       time.monotonic() - t0)
                        warned = time.monotonic()
                    time.sleep(sleep)
                    sleep = min(sleep * 2, 0.02)
            sleep = 0.0005
            while True:
                try:
                    os.symlink(self.path, self.lock_file)
                    break
                except FileExistsError:
                    try:
                        age = time.time() - os.lstat(self.lock_file).st_mtime
                    except FileNotFoundError:
                        continue
                    if age > self.stale_after_s:
                        with contextlib.suppress(FileNotFoundError):
                            os.unlink(self.lock_file)
                        msg = (f"removed a stale journal lock {self.lock_file} ({age:.0f} s old, left by a killed "
                               "writer)")
                        logger.warning(msg)
                        self.notes.append(msg)
                        continue
                    time.sleep(sleep)
                    sleep = min(sleep * 2, 0.02)
        except BaseException:
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)
            raise
        self._fd = fd
        return True

    def release(self) -> None:
        try:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.lock_file)
        finally:
            fd, self._fd = self._fd, None
            if fd is not None:
                with contextlib.suppress(OSError):
                    fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)


def salvage_journal(path, *, keep_damaged: bool = True) -> dict:
    """Recover a damaged journal: keep every record optuna can replay, drop the damaged lines (not
    JSON, or JSON but not a whole record: :func:`journal_record_problem`).

    The original is kept as ``<name>.damaged-<UTC time>`` (unless ``keep_damaged=False``), the new
    file is written next to it and renamed over the journal (atomic). exodesign writes each trial
    as ONE self-contained record, so dropping a damaged line loses that line's trial only and the
    rest replays consistently. A journal holding per-operation records written by plain optuna
    clients (op codes 5–9, which name trials by position) after a damaged line cannot be salvaged
    safely: :class:`StorageError` then, nothing changed. Returns ``{"kept", "dropped",
    "dropped_lines", "backup"}``. Run it while no process writes to the journal.
    """
    path = Path(path)
    kept, dropped = [], []
    data = path.read_bytes()
    *whole, tail = data.split(b"\n")          # tail: a last line without newline (b"" if none)
    first_bad = None
    for i, raw in enumerate(whole):
        try:
            log = json.loads(raw)
            ok = journal_record_problem(log) is None       # a record optuna can replay
        except ValueError:
            ok = False
        if not ok:
            first_bad = i if first_bad is None else first_bad
            dropped.append(i + 1)
            continue
        if first_bad is not None and int(log["op_code"]) == 0:
            raise StorageError(f"{path}: a study is created (record {i + 1}) after the damaged record "
                               f"{first_bad + 1}, which may have created another; study numbers could shift. "
                               "Not salvaged (nothing changed); restore the file from a backup")
        if first_bad is not None and int(log["op_code"]) in (5, 6, 7, 8, 9, 10):
            raise StorageError(f"{path}: record {i + 1} refers to trials by position after the damaged "
                               f"record {first_bad + 1}; dropping the damaged one would misattribute it. "
                               "Not salvaged (nothing changed); restore the file from a backup")
        kept.append(raw + b"\n")
    if tail:
        dropped.append(len(whole) + 1)         # a write cut by a kill: never a record
    backup = None
    if keep_damaged:
        backup = path.with_name(f"{path.name}.damaged-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}")
        backup.write_bytes(data)
    atomic_write(path, lambda p: Path(p).write_bytes(b"".join(kept)), fsync=True)
    return {"kept": len(kept), "dropped": len(dropped), "dropped_lines": dropped,
            "backup": None if backup is None else str(backup)}


# ---- journal hygiene after a hard kill ---------------------------------------------------------
def repair_journal_tail(path) -> int:
    """Truncate a partial last line (a write cut by a kill); returns the bytes dropped."""
    path = Path(path)
    if not path.exists():
        return 0
    size = path.stat().st_size
    if size == 0:
        return 0
    with open(path, "rb+") as f:
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return 0
        # find the last newline
        block = 1 << 16
        pos = size
        keep = 0
        while pos > 0:
            lo = max(0, pos - block)
            f.seek(lo)
            chunk = f.read(pos - lo)
            i = chunk.rfind(b"\n")
            if i >= 0:
                keep = lo + i + 1
                break
            pos = lo
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    return size - keep


def remove_stale_lock(journal_path, min_age_s: float = STALE_LOCK_AGE_S) -> bool:
    """Remove ``<journal>.lock`` left by a killed writer (call only while holding the run lock)."""
    lock = str(journal_path) + ".lock"
    try:
        st = os.lstat(lock)
    except FileNotFoundError:
        return False
    if time.time() - st.st_mtime < min_age_s:
        time.sleep(min_age_s)
        if not os.path.lexists(lock):
            return False
    try:
        os.unlink(lock)
    except FileNotFoundError:
        return False
    return True


def prepare_journal(journal_path) -> list[str]:
    """Make a journal file safe to append to after a crash; returns what was done (for the log)."""
    notes = []
    dropped = repair_journal_tail(journal_path)
    if dropped:
        notes.append(f"dropped a partial last record of {dropped} bytes from {journal_path} "
                     "(a write cut by a kill; every complete record before it is kept)")
    if remove_stale_lock(journal_path):
        notes.append(f"removed a stale journal lock {journal_path}.lock (left by a killed writer)")
    return notes


# ---- opening storages --------------------------------------------------------------------------
@dataclass
class StorageHandle:
    """An opened storage and how to write a generation to it."""

    storage: BaseStorage
    url: str
    kind: str                       # "journal" | "rdb" | "object"
    backend: BatchedJournalFileBackend | None = None
    notes: list = field(default_factory=list)

    def batch(self):
        """Context in which a generation's trials are written (one append for the journal)."""
        return self.backend.batch() if self.backend is not None else contextlib.nullcontext()

    @property
    def journal_path(self) -> Path | None:
        return Path(self.backend.file_path) if self.backend is not None else None


def _errno_name(e: OSError) -> str | int | None:
    """The symbolic name of an OSError's errno (``ENOSPC``), else the number (or None)."""
    return e.errno if e.errno is None else errno.errorcode.get(e.errno, e.errno)


def journal_url(path) -> str:
    return JOURNAL_PREFIX + str(Path(path).resolve())


def default_storage_url(run_dir) -> str:
    """The embedded storage of a run folder: ``journal:<run_dir>/study.journal``."""
    return journal_url(Path(run_dir) / JOURNAL_NAME)


def recorded_storage_url(run_dir, info: dict) -> str | None:
    """The storage a run folder's record (``run.json``) names: for an embedded run the folder's
    own journal, wherever the folder is now (moved or copied); else the recorded URL."""
    if info.get("embedded", False):
        return default_storage_url(run_dir)
    return info.get("storage_url")


def is_journal_url(url: str) -> bool:
    return isinstance(url, str) and url.startswith(JOURNAL_PREFIX)


def journal_path_of(url: str) -> Path:
    return Path(url[len(JOURNAL_PREFIX):])


def is_shared_url(url) -> bool:
    """A storage several hosts can share (an RDB URL). The CLI uses the worker mode for these."""
    return isinstance(url, str) and "://" in url and not is_journal_url(url)


#: Connection parameters whose value is a secret or names a file of secrets, matched in any case:
#: libpq's ``password``, ``passfile`` (a path to a password file), ``sslpassword`` (of the client
#: key) and ``oauth_client_secret`` (PostgreSQL 18, "Parameter Key Words"), and ``passwd`` (the
#: MySQL drivers' alias of password).
SECRET_URL_PARAMETERS = frozenset({"password", "passfile", "sslpassword", "oauth_client_secret", "passwd"})
#: What a masked secret is shown as.
SECRET_MASK = "***"
#: ``scheme://[user[:password]@]`` as sqlalchemy's ``make_url`` reads it (the password runs to the next ``@``).
_URL_HEAD = re.compile(r"^(?P<scheme>[\w+.-]+://)(?:(?P<user>[^:/]*)(?::(?P<password>[^@]*))?@)?")
#: ``key = value`` of a libpq keyword/value connection string (``host=db password='x y'``).
_CONNINFO_SECRET = re.compile(r"(?i)(?<![\w.])(" + "|".join(sorted(SECRET_URL_PARAMETERS)) +
                              r")(\s*=\s*)('(?:[^'\\]|\\.)*'|[^\s]*)")


def _url_parts(url: str):
    """(scheme + user, has a userinfo, its password or None, host/port/database, has a query, query
    items [(separator, lower-case key, item)]) of a storage URL, split the way sqlalchemy's
    ``make_url`` reads it (items also split at ``;``); an ``@`` left in the host part (an unencoded
    ``@`` of the password) still counts as the password's. None if it is no ``scheme://`` URL."""
    m = _URL_HEAD.match(url)
    if m is None:
        return None
    rest = url[m.end():]
    password = m.group("password")
    if password is not None:
        host_part = re.split(r"[/?]", rest, maxsplit=1)[0]
        if "@" in host_part:                        # postgresql://u:p@ss@host/db: the password is p@ss
            cut = host_part.rindex("@") + 1
            password = password + "@" + host_part[:cut - 1]
            rest = rest[cut:]
    head = m.group("scheme") + ("" if m.group("user") is None else m.group("user"))
    q = rest.find("?")
    middle, query = (rest, None) if q < 0 else (rest[:q], rest[q + 1:])
    items = []
    if query is not None:
        pieces = re.split(r"([&;])", query)
        for i, item in enumerate(pieces[0::2]):
            key = unquote_plus(item.split("=", 1)[0]).strip().lower()
            items.append(("" if i == 0 else pieces[2 * i - 1], key, item))
    return head, m.group("user") is not None, password, middle, query is not None, items


def mask_storage_url(url, *, drop: bool = False):
    """A storage URL with every password-bearing part masked (``***``) or, with ``drop``, removed.

    The one place the URL grammar's secrets are known (see :data:`SECRET_URL_PARAMETERS`): the
    password of the userinfo (``postgresql://user:PASSWORD@host/db``) and the value of every secret
    query parameter (``?password=…``, ``&PASSWORD=…``, ``passfile=…``, ``sslpassword=…``, in any
    position and case), and of a libpq keyword/value string (``host=db password=…``). ``journal:``
    paths are left as they are. ``drop=True`` is the form that may be written down (run.json,
    metadata, report, study attributes): the secret parts are gone, so reconnecting takes the
    password from ``PGPASSWORD`` or a password file (``~/.pgpass``, ``PGPASSFILE``), which libpq
    reads; ``drop=False`` is the form for messages and logs."""
    if not isinstance(url, str):
        return url if drop or url is None else str(url)
    if is_journal_url(url):
        return url
    parts = _url_parts(url) if "://" in url else None
    if parts is None:
        return _CONNINFO_SECRET.sub(lambda m: "" if drop else m.group(1) + m.group(2) + SECRET_MASK, url)
    head, has_user, password, middle, has_query, items = parts
    out = head
    if password is not None and not drop:
        out += ":" + SECRET_MASK
    if has_user:
        out += "@"
    out += middle
    kept = []
    for sep, key, item in items:
        if key in SECRET_URL_PARAMETERS:
            if drop:
                continue
            if "=" in item:
                item = item.split("=", 1)[0] + "=" + SECRET_MASK
        kept.append((sep, item))
    if kept:
        out += "?" + kept[0][1] + "".join(sep + item for sep, item in kept[1:])
    elif has_query and not drop:
        out += "?"
    return out


def url_secrets(url) -> list[str]:
    """The secret values a storage URL holds (as written and percent-decoded), longest first: what
    :func:`mask_secrets` takes out of a driver's message."""
    if not isinstance(url, str) or is_journal_url(url):
        return []
    found = []
    parts = _url_parts(url) if "://" in url else None
    if parts is None:
        found += [m.group(3).strip("'") for m in _CONNINFO_SECRET.finditer(url)]
    else:
        _, _, password, _, _, items = parts
        found += [] if password is None else [password]
        found += [item.split("=", 1)[1] for _, key, item in items if key in SECRET_URL_PARAMETERS and "=" in item]
    out = set()
    for v in found:
        out |= {v, unquote(v), unquote_plus(v)}
    env = os.environ.get("PGPASSWORD")
    if env:
        out.add(env)
    return sorted((v for v in out if len(v) >= 3), key=len, reverse=True)


def mask_secrets(text: str, url) -> str:
    """``text`` (a driver's error message, say) with every secret of ``url`` — and ``PGPASSWORD`` —
    replaced by ``***``."""
    text = str(text)
    for v in url_secrets(url):
        text = text.replace(v, SECRET_MASK)
    return text


def shown_url(url) -> str:
    """A storage URL for messages and logs: every secret masked (:func:`mask_storage_url`)."""
    return mask_storage_url(url)


def stored_url(url):
    """A storage URL as it may be written down (run.json, metadata, report, study attributes):
    every secret removed (:func:`mask_storage_url` with ``drop``). The password stays with the
    process that was given it; a later ``exodesign report``/``worker``/``--resume`` gets it from
    ``--storage`` or, for PostgreSQL, from ``PGPASSWORD`` or a password file (``~/.pgpass``,
    ``PGPASSFILE``), which libpq reads."""
    return mask_storage_url(url, drop=True)


def same_storage(a, b) -> bool:
    """Two storage URLs name the same storage (passwords ignored)."""
    return stored_url(a) == stored_url(b)


def run_storage_url(run_dir, info: dict | None, study_name: str, url: str | None, resume: bool) -> tuple[str, bool]:
    """The storage of a run folder: (URL, embedded).

    ``url``: the one given (``--storage`` or the study file's); none → on resume the one ``run.json``
    (``info``) recorded, else the folder's embedded journal. Raises :class:`StorageError` for a fresh
    run on a folder that holds one, a resume on another storage than the run's, or nothing to resume.
    """
    run_dir = Path(run_dir)
    if url is None and resume and info and info.get("storage_url") and not info.get("embedded", False):
        url = info["storage_url"]
    embedded = url is None
    if url is None:
        url = default_storage_url(run_dir)
    embedded_path = run_dir / JOURNAL_NAME
    if not resume:
        if info is not None or (embedded_path.exists() and embedded_path.stat().st_size > 0):
            raise StorageError(f"{run_dir}: already holds a run (study {info.get('study_name', study_name) if info else study_name!r});"
                               " resume it (resume=True, --resume) or choose another run folder")
    elif info is not None and not info.get("embedded", False) and info.get("storage_url") is not None \
            and not same_storage(info["storage_url"], url):
        raise StorageError(f"{run_dir}: the run used storage {shown_url(info['storage_url'])}, not {shown_url(url)}")
    if resume and is_journal_url(url) and not journal_path_of(url).exists():
        raise StorageError(f"nothing to resume: {journal_path_of(url)} does not exist")
    return url, embedded


def open_storage(url, *, prepare: bool = False, shared: bool = False) -> StorageHandle:
    """Open a storage: ``journal:<path>``, an RDB URL, or an optuna storage object.

    ``prepare``: repair the journal after a crash first (see :func:`prepare_journal`); only safe
    while holding the run-folder lock. ``shared``: several processes write the storage — the
    journal gets :class:`SharedJournalLock` (which also breaks a killed writer's lock at once)
    and the runner's writes go through :meth:`BatchedJournalFileBackend.locked_batch`.
    Errors (no permission, unreachable server, missing driver) are :class:`StorageError`.
    """
    if isinstance(url, BaseStorage):
        return StorageHandle(url, repr(url), "object")
    if is_journal_url(url):
        path = journal_path_of(url)
        _check_journal_file(url, path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            notes = prepare_journal(path) if prepare else []
            backend = BatchedJournalFileBackend(path, SharedJournalLock(path) if shared else None)
        except (OSError, ValueError) as e:       # ValueError: a NUL byte in the path
            name = getattr(e, "filename", None)
            raise StorageError(f"storage {url}: cannot open the journal ({getattr(e, 'strerror', None) or e}"
                               f"{': ' + str(name) if name else ''})") from None
        try:
            storage = JournalStorage(backend)
        except OSError as e:
            raise StorageError(f"storage {url}: cannot open the journal ({e.strerror or e}"
                               f"{': ' + e.filename if getattr(e, 'filename', None) else ''})") from None
        except (KeyError, ValueError, TypeError, AssertionError, AttributeError, IndexError) as e:
            # a record that passed journal_record_problem but that optuna still cannot replay
            n = backend.last_decoded
            raise JournalCorruptError(path, n, backend.offset_of(n), f"optuna cannot replay it: "
                                      f"{type(e).__name__}: {e}") from None
        return StorageHandle(storage, url, "journal", backend, notes)
    _check_rdb_url(url)
    try:
        # several workers: a connection dropped by a server restart is replaced, not reused
        kw: dict[str, Any] = {"engine_kwargs": {"pool_pre_ping": True}} if shared and not url.startswith("sqlite") else {}
        rdb = optuna.storages.RDBStorage(url, **kw)
    except Exception as e:  # noqa: BLE001 — bad URL, missing driver, unreachable server
        raise _cannot_open(url, e) from None
    return StorageHandle(rdb, url, "rdb")


def _check_journal_file(url, path: Path) -> None:
    """A journal storage is a regular file (or one to create): a device (``/dev/null``), FIFO,
    socket or folder is refused in one line."""
    import stat

    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):       # no file yet (its folder is made, or refused, later)
        return
    except (OSError, ValueError) as e:
        raise StorageError(f"storage {url}: cannot open the journal ({getattr(e, 'strerror', None) or e})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a device, FIFO or socket"
        raise StorageError(f"storage {url}: {path} is not a regular file ({kind}); a journal storage is a file "
                           "of its own (a new or an existing journal)")


def _check_rdb_url(url) -> None:
    if not isinstance(url, str) or "://" not in url:
        raise StorageError(f"storage {shown_url(url)!r}: expected an optuna storage URL (sqlite:///…, postgresql://…) "
                           f"or {JOURNAL_PREFIX}<path>")


def _cannot_open(url, e: BaseException) -> StorageError:
    """The one-line error of a storage that does not open (the driver's first line, secrets masked)."""
    text = str(e).strip()
    why = mask_secrets(text.splitlines()[0], url) if text else ""
    return StorageError(f"storage {shown_url(url)}: cannot open ({type(e).__name__}: {why})")


def check_storage(url) -> None:
    """What opening ``url`` for a run checks, creating and writing nothing (``exodesign validate``).

    A journal: a regular file whose every record can be replayed (:class:`JournalCorruptError`
    otherwise), or no file yet (its folder is the caller's to check). An RDB URL: the database
    answers (one connection and ``SELECT 1``; an SQLite file that does not exist yet needs its
    folder). Errors are the one-line :class:`StorageError` of :func:`open_storage`."""
    if is_journal_url(url):
        path = journal_path_of(url)
        _check_journal_file(url, path)
        if path.exists():
            try:
                for _ in BatchedJournalFileBackend(path)._read_file(0):
                    pass
            except OSError as e:
                raise StorageError(f"storage {url}: cannot read the journal ({e.strerror or e})") from None
        return
    _check_rdb_url(url)
    try:
        import sqlalchemy

        u = sqlalchemy.engine.make_url(url)
        if u.get_backend_name() == "sqlite":
            db = u.database
            if db and db != ":memory:" and not db.startswith("file:") and not Path(db).exists():
                folder = Path(db).parent
                if not folder.is_dir():
                    raise StorageError(f"storage {shown_url(url)}: cannot open (the folder {folder} of the database "
                                       "file does not exist)")
                return
        kw: dict[str, Any] = {}
        if u.get_backend_name() == "postgresql" and "connect_timeout" not in u.query:
            kw["connect_args"] = {"connect_timeout": 10}
        engine = sqlalchemy.create_engine(u, **kw)
        try:
            with engine.connect() as c:
                c.execute(sqlalchemy.text("SELECT 1"))
        finally:
            engine.dispose()
    except StorageError:
        raise
    except Exception as e:  # noqa: BLE001 — bad URL, missing driver, unreachable server, bad credentials
        raise _cannot_open(url, e) from None


def study_names(storage: BaseStorage) -> list[str]:
    return [s.study_name for s in storage.get_all_studies()]


# ---- the run folder ----------------------------------------------------------------------------
class RunFolderLock:
    """``flock`` on the run folder (no file written; the kernel releases it on death).

    Exclusive for the single-process runner; ``shared=True`` for the workers of a multi-worker
    run (any number of them together, but never together with a single-process runner).
    """

    def __init__(self, run_dir, shared: bool = False):
        self.run_dir = Path(run_dir)
        self.shared = shared
        self._fd: int | None = None

    def acquire(self) -> "RunFolderLock":
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.run_dir, os.O_RDONLY)
        except OSError as e:
            raise StorageError(f"{self.run_dir}: cannot use the run folder ({e.strerror or e})") from None
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except OSError as e:
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                if self.shared:
                    raise StorageError(f"{self.run_dir}: a single-process exodesign run (without --workers) is using "
                                       "this run folder; workers can join only a run started with --workers") from None
                raise StorageError(f"{self.run_dir}: another exodesign run is using this run folder") from None
            logger.warning("%s: cannot lock the run folder (%s); continuing without the lock", self.run_dir, e)
            return self
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_UN)
            finally:
                os.close(self._fd)
                self._fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()

    @staticmethod
    def holders(run_dir) -> list[int]:
        """Process ids on this host that hold a :class:`RunFolderLock` on ``run_dir`` (the lock
        records nothing itself; read from Linux's ``/proc/locks``, [] where it is not available)."""
        try:
            st = os.stat(run_dir)
            lines = Path("/proc/locks").read_text().splitlines()
        except OSError:
            return []
        dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
        exact, same_inode = [], []
        for line in lines:
            f = line.split()
            if len(f) < 6 or f[1] != "FLOCK" or not f[4].isdigit():       # "->" lines: waiting, not holding
                continue
            if f[5] == dev:
                exact.append(int(f[4]))
            elif f[5].rsplit(":", 1)[-1] == str(st.st_ino):
                same_inode.append(int(f[4]))
        return sorted(set(exact or same_inode))


def read_run_json(run_dir) -> dict | None:
    p = Path(run_dir) / RUN_JSON
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise StorageError(f"{p}: unreadable run record ({e})") from None


def write_run_json(run_dir, data: dict) -> None:
    """Write ``run.json`` atomically (temp file + fsync + rename); :class:`StorageError` if it cannot.

    A failed write leaves the previous ``run.json`` as it was (and no temp file)."""
    p = Path(run_dir) / RUN_JSON
    try:
        write_text(p, json.dumps(data, indent=2, default=str) + "\n", fsync=True)
    except OSError as e:
        raise StorageError(f"{p}: cannot write the run record ({_errno_name(e)}: "
                           f"{e.strerror or e}); the trials in the storage are not affected") from None


def load_run_study(run_dir, study_name: str | None = None) -> optuna.Study:
    """The optuna Study of a run folder (read ``run.json`` for its storage and name).

    Read-only use is safe while the run goes on (journal readers take no lock)."""
    info = read_run_json(run_dir)
    if info is None:
        raise StorageError(f"{run_dir}: no {RUN_JSON} (not a run folder)")
    url = recorded_storage_url(run_dir, info) or default_storage_url(run_dir)
    if is_journal_url(url) and not journal_path_of(url).exists():
        url = default_storage_url(run_dir)          # the folder was moved: the journal moved with it
    handle = open_storage(url)
    return optuna.load_study(study_name=study_name or info["study_name"], storage=handle.storage)


# ---- several writers: atomic "count, then add at most the budget" ----------------------------------
#: The user attr every trial the runner evaluated carries (trials without it — a plain optuna
#: client's, or ones marked FAIL after a kill — are not counted toward a budget).
EVALUATED_ATTR = "generation"
#: Study system attr prefix of the worker registry (``exodesign:worker:<index>`` → its record).
WORKER_KEY = "exodesign:worker:"
#: Prefix of the deterministic mode's chunk claims (study system attrs ``exodesign:claim:<generation>:<chunk>``).
CLAIM_KEY = "exodesign:claim:"
#: How worker k's sampler seed follows from the run's seed (recorded in run.json and the report).
SEED_DERIVATION = "numpy.random.SeedSequence(seed, spawn_key=(worker_index,))"


def is_evaluated_trial(t) -> bool:
    return t.state.is_finished() and EVALUATED_ATTR in t.user_attrs


class SharedStore:
    """A study in a storage that several processes write; every write is atomic w.r.t. the budget.

    * :meth:`commit` — in ONE critical section (journal: the journal lock, one append + fsync;
      RDB: one transaction holding the study row lock, the same lock optuna takes to number a new
      trial): count the evaluated trials stored, add at most ``budget −`` that many of the given
      finished trials, return the numbers they got. Concurrent workers therefore never store more
      than the budget, numbers are unique (the storage assigns them) and a kill in the middle
      leaves nothing (a journal append is cut back or ignored, a transaction is rolled back).
    * :meth:`new_trials` — the trials stored since the last call (incremental: the journal replays
      only new lines, the RDB reads only trial ids above the last one seen).
    * :meth:`claim_workers` — the next free worker indices of the registry (atomic the same way).
    """

    def __init__(self, handle: StorageHandle, study_id: int):
        self.handle = handle
        self.storage = handle.storage
        self.study_id = study_id
        self._pos = 0            # journal: trials of the study seen (by position = number)
        self._last_id = -1       # rdb: highest trial id seen
        if handle.kind == "rdb":
            rdb_models()         # fail early if optuna moved them

    # -- reading ---------------------------------------------------------------------------------
    def new_trials(self, skip: set[int] | frozenset = frozenset()) -> tuple[list, int]:
        """(the trials stored since the last call whose numbers are not in ``skip``, how many were).

        ``skip``: this worker's own trial numbers — already in its working copy, so the RDB does
        not even read them back (optuna's ORM reader costs ≈ 2 ms per trial; the one here reads
        the rows with five plain SELECTs)."""
        if self.handle.kind == "rdb":
            trials, n_skipped, last = rdb_trials_after(self.storage, self.study_id, self._last_id, skip)
            self._last_id = last
            return trials, n_skipped
        trials = self.storage.get_all_trials(self.study_id, deepcopy=False)
        new = trials[self._pos:]
        self._pos = len(trials)
        keep = [t for t in new if t.number not in skip]
        return keep, len(new) - len(keep)

    def n_evaluated(self) -> int:
        if self.handle.kind == "rdb":
            return rdb_count_evaluated(self.storage, self.study_id)
        return sum(is_evaluated_trial(t) for t in self.storage.get_all_trials(self.study_id, deepcopy=False))

    # -- writing ---------------------------------------------------------------------------------
    def commit(self, trials: list, budget: int | None, at: int | None = None) -> list[int]:
        """Store (up to the budget) these finished trials atomically; the numbers they got, in order.

        ``at``: the position of ``trials[0]`` in the study's sequence of evaluated trials (the
        deterministic mode). Those already stored at their positions are skipped, the rest are
        stored only if the sequence has reached ``at`` (no gap); otherwise nothing is stored."""
        if not trials:
            return []
        if self.handle.kind == "rdb":
            return rdb_commit(self.storage, self.study_id, trials, budget, at)
        if self.handle.kind != "journal":
            raise StorageError("several workers need a journal or an RDB storage")
        backend = self.handle.backend
        assert backend is not None                                    # a journal handle has its backend
        self.storage.get_all_trials(self.study_id, deepcopy=False)   # replay others' new records outside the lock
        with backend.locked():
            stored = self.storage.get_all_trials(self.study_id, deepcopy=False)
            n_eval = self._count_evaluated(stored)
            take = positioned(trials, n_eval, at)
            k = len(take) if budget is None else max(0, min(len(take), budget - n_eval))
            return journal_append_trials(self.storage, backend, self.study_id, take[:k], WORKER_ID)

    def _count_evaluated(self, stored) -> int:
        """Evaluated trials among the study's (incremental: trials never change once finished)."""
        seen, n = getattr(self, "_counted", (0, 0))
        if seen > len(stored):
            seen, n = 0, 0
        for t in stored[seen:]:
            if not t.state.is_finished():           # may still change: count from here next time
                break
            n += is_evaluated_trial(t)
            seen += 1
        self._counted = (seen, n)
        return n + sum(is_evaluated_trial(t) for t in stored[seen:])

    def claim(self, key: str, record: dict) -> dict | None:
        """Set the study system attr ``key`` to ``record`` unless it is set (atomic, like a commit):
        None if this call set it, else the record that was there."""
        key = CLAIM_KEY + key
        if self.handle.kind == "rdb":
            return rdb_claim_key(self.storage, self.study_id, key, record)
        backend = self.handle.backend
        assert backend is not None                # not RDB: a journal (open_storage gives it its backend)
        with backend.locked_batch():
            held = self.storage.get_study_system_attrs(self.study_id).get(key)
            if held is None:
                self.storage.set_study_system_attr(self.study_id, key, record)
        return held

    def claims(self, prefix: str) -> dict[str, dict]:
        """The claims whose keys start with ``prefix`` (without :data:`CLAIM_KEY`)."""
        attrs = self.storage.get_study_system_attrs(self.study_id)
        return {k[len(CLAIM_KEY):]: v for k, v in attrs.items() if k.startswith(CLAIM_KEY + prefix)}

    def claim_workers(self, n: int, make_record) -> list[int]:
        """Reserve the next ``n`` worker indices; ``make_record(index)`` → the JSON record stored."""
        if self.handle.kind == "rdb":
            return rdb_claim(self.storage, self.study_id, n, make_record)
        backend = self.handle.backend
        assert backend is not None                # not RDB: a journal (open_storage gives it its backend)
        with backend.locked_batch():
            attrs = self.storage.get_study_system_attrs(self.study_id)
            start = 1 + max((int(k[len(WORKER_KEY):]) for k in attrs if k.startswith(WORKER_KEY)), default=-1)
            for i in range(start, start + n):
                self.storage.set_study_system_attr(self.study_id, f"{WORKER_KEY}{i}", make_record(i))
        return list(range(start, start + n))

    def set_worker_record(self, index: int, record: dict) -> None:
        self.storage.set_study_system_attr(self.study_id, f"{WORKER_KEY}{index}", record)

    def worker_records(self) -> dict[int, dict]:
        attrs = self.storage.get_study_system_attrs(self.study_id)
        return {int(k[len(WORKER_KEY):]): v for k, v in sorted(attrs.items()) if k.startswith(WORKER_KEY)}


# ---- RDB: bulk reads and writes in optuna's schema (its tables: optuna_private.rdb_models) --------
def rdb_count_evaluated(storage, sid: int) -> int:

    with rdb_session(storage) as session:
        return _rdb_count_evaluated(session, sid)


#: Waits between the attempts of an RDB commit that failed (rolled back) [s].
RDB_RETRY_S = (0.2, 0.5, 1.0, 2.0, 4.0, 8.0)


def _safe_url(storage) -> str:
    """The storage URL with its secrets masked (:func:`mask_storage_url`)."""
    url = getattr(storage, "url", None)
    return shown_url(url) if isinstance(url, str) else "<rdb>"


def _rdb_lock_study(session, study_id: int) -> None:
    """Take the study row's write lock for the rest of the transaction (PostgreSQL/MySQL: a row
    lock that also serialises optuna's own trial numbering; SQLite: the database write lock)."""
    import sqlalchemy as sa

    t = rdb_models().StudyModel.__table__
    res = session.execute(sa.update(t).where(t.c.study_id == study_id).values(study_name=t.c.study_name))
    if res.rowcount == 0:
        raise StorageError(f"study id {study_id} is not in the storage (deleted?)")


def _rdb_count_evaluated(session, study_id: int) -> int:
    import sqlalchemy as sa
    from optuna.trial import TrialState

    m = rdb_models()
    tr, ua = m.TrialModel.__table__, m.TrialUserAttributeModel.__table__
    q = (sa.select(sa.func.count()).select_from(tr.join(ua, ua.c.trial_id == tr.c.trial_id))
         .where(tr.c.study_id == study_id, ua.c.key == EVALUATED_ATTR,
                tr.c.state.in_([TrialState.COMPLETE, TrialState.FAIL])))
    return int(session.execute(q).scalar_one())


def _utc_naive(dt):
    from datetime import timezone

    return None if dt is None else dt.astimezone(timezone.utc).replace(tzinfo=None)


def positioned(trials: list, n_eval: int, at: int | None) -> list:
    """The trials to store when ``n_eval`` evaluated trials are stored and ``trials[0]`` belongs at
    position ``at`` (None: anywhere): the ones not stored yet, or none if there is a gap."""
    if at is None:
        return trials
    if n_eval < at or n_eval >= at + len(trials):
        return []
    return trials[n_eval - at:]


def rdb_commit(storage, study_id: int, trials: list, budget: int | None, at: int | None = None) -> list[int]:
    """Bulk-insert finished trials in optuna's schema, in one transaction under the study lock.

    optuna's ``add_trials`` does ORM work per parameter and attribute (≈ 40 ms per 24-parameter
    trial on PostgreSQL here); this writes the same rows with a handful of multi-row INSERTs.
    Read back through optuna, the trials are identical (tested)."""
    import sqlalchemy as sa
    from optuna.distributions import distribution_to_json

    m = rdb_models()
    T = m.TrialModel.__table__
    for attempt in range(len(RDB_RETRY_S) + 1):
        try:
            with rdb_session(storage) as session:
                _rdb_lock_study(session, study_id)
                if attempt:      # did the failed attempt commit after all (an error after COMMIT)?
                    done = _rdb_find_stored(session, study_id, trials)
                    if done is not None:
                        return done
                n_eval = _rdb_count_evaluated(session, study_id)
                take = positioned(trials, n_eval, at)
                k = len(take) if budget is None else max(0, min(len(take), budget - n_eval))
                if k == 0:
                    return []
                n0 = int(session.execute(sa.select(sa.func.count()).select_from(T)
                                         .where(T.c.study_id == study_id)).scalar_one())
                take = take[:k]
                _insert_rows(session, T, [
                    {"number": n0 + i, "study_id": study_id, "state": t.state,
                     "datetime_start": _utc_naive(t.datetime_start), "datetime_complete": _utc_naive(t.datetime_complete)}
                    for i, t in enumerate(take)])
                ids = dict(session.execute(sa.select(T.c.number, T.c.trial_id)
                                           .where(T.c.study_id == study_id, T.c.number >= n0)).all())
                values, params, uattrs, sattrs = [], [], [], []
                for i, t in enumerate(take):
                    tid = ids[n0 + i]
                    if t.values is not None:
                        for j, v in enumerate(t.values):
                            sv, vt = m.TrialValueModel.value_to_stored_repr(v)
                            values.append({"trial_id": tid, "objective": j, "value": sv, "value_type": vt})
                    for name, value in t.params.items():
                        d = t.distributions[name]
                        params.append({"trial_id": tid, "param_name": name, "param_value": d.to_internal_repr(value),
                                       "distribution_json": distribution_to_json(d)})
                    uattrs += [{"trial_id": tid, "key": k_, "value_json": json.dumps(v)} for k_, v in t.user_attrs.items()]
                    sattrs += [{"trial_id": tid, "key": k_, "value_json": json.dumps(v)} for k_, v in t.system_attrs.items()]
                for model, rows in ((m.TrialValueModel, values), (m.TrialParamModel, params),
                                    (m.TrialUserAttributeModel, uattrs), (m.TrialSystemAttributeModel, sattrs)):
                    _insert_rows(session, model.__table__, rows)
            return list(range(n0, n0 + k))
        except optuna.exceptions.StorageInternalError as e:
            # a deadlock, a serialisation failure, a dropped connection or a server restarting:
            # the transaction was rolled back — retry for ≈ 15 s before giving up
            if attempt == len(RDB_RETRY_S):
                why = mask_secrets(str(e.__cause__ or e).strip().splitlines()[0], getattr(storage, "url", None))
                raise StorageError(f"storage {_safe_url(storage)}: cannot store {len(trials)} trial(s) ({why}); "
                                   "they are NOT stored (the transaction was rolled back)") from None
            logger.warning("storage %s: storing %d trial(s) failed (%s); retrying in %.1f s", _safe_url(storage),
                           len(trials), mask_secrets(str(e.__cause__ or e).strip().splitlines()[0],
                                                     getattr(storage, "url", None)), RDB_RETRY_S[attempt])
            time.sleep(RDB_RETRY_S[attempt])
    raise AssertionError("unreachable")


def _rdb_find_stored(session, study_id: int, trials: list) -> list[int] | None:
    """The numbers of these trials if an earlier attempt stored them (matched by their start and
    completion times, microseconds, in order), else None — so a retried commit never stores a
    generation twice."""
    import sqlalchemy as sa

    T = rdb_models().TrialModel.__table__
    first = trials[0]
    hit = session.execute(sa.select(T.c.number).where(
        T.c.study_id == study_id, T.c.datetime_start == _utc_naive(first.datetime_start),
        T.c.datetime_complete == _utc_naive(first.datetime_complete)).order_by(T.c.number)).scalars().first()
    if hit is None:
        return None
    rows = session.execute(sa.select(T.c.number, T.c.datetime_start, T.c.datetime_complete)
                           .where(T.c.study_id == study_id, T.c.number >= hit, T.c.number < hit + len(trials))
                           .order_by(T.c.number)).all()
    k = 0
    for r, t in zip(rows, trials):
        if r.number != hit + k or r.datetime_start != _utc_naive(t.datetime_start) \
                or r.datetime_complete != _utc_naive(t.datetime_complete):
            break
        k += 1
    logger.warning("a failed commit had stored %d trial(s) after all (numbers %d…); not storing them again", k, hit)
    return list(range(hit, hit + k))


def _insert_rows(session, table, rows) -> None:
    """Insert rows into one of optuna's tables: PostgreSQL (psycopg 3) ``COPY … FROM STDIN`` — one
    stream, ≈ 5× faster than a pipelined executemany; elsewhere a plain executemany."""
    import sqlalchemy as sa

    if not rows:
        return
    conn = session.connection()
    raw: Any = getattr(conn.connection, "driver_connection", None)   # the driver's own connection
    if conn.dialect.name == "postgresql" and conn.dialect.driver == "psycopg" and hasattr(raw, "cursor"):
        cols = list(rows[0])
        types = {c: table.c[c].type for c in cols}
        conv = {c: (lambda v: v.name) if isinstance(types[c], sa.Enum) else None for c in cols}
        with raw.cursor() as cur:
            with cur.copy(f'COPY {table.name} ({", ".join(cols)}) FROM STDIN') as cp:
                for r in rows:
                    cp.write_row([r[c] if (f := conv[c]) is None or r[c] is None else f(r[c]) for c in cols])
        return
    session.execute(sa.insert(table), rows)


def rdb_trials_after(storage, study_id: int, last_trial_id: int, skip) -> tuple[list, int, int]:
    """FrozenTrials of the study with ids above ``last_trial_id`` whose numbers are not in ``skip``,
    built as optuna's ``RDBStorage`` builds them (tested equal); (trials, n skipped, new last id)."""
    import sqlalchemy as sa
    from optuna.distributions import json_to_distribution
    from optuna.trial import FrozenTrial

    m = rdb_models()
    T, P, V = m.TrialModel.__table__, m.TrialParamModel.__table__, m.TrialValueModel.__table__
    UA, SA, IV = (m.TrialUserAttributeModel.__table__, m.TrialSystemAttributeModel.__table__,
                  m.TrialIntermediateValueModel.__table__)
    with rdb_session(storage) as session:
        rows = session.execute(sa.select(T.c.trial_id, T.c.number, T.c.state, T.c.datetime_start,
                                         T.c.datetime_complete)
                               .where(T.c.study_id == study_id, T.c.trial_id > last_trial_id)
                               .order_by(T.c.trial_id)).all()
        if not rows:
            return [], 0, last_trial_id
        last = rows[-1].trial_id
        load = [r for r in rows if r.number not in skip]
        by_id: dict[int, dict[str, Any]] = {r.trial_id: {"params": [], "values": {}, "user": {}, "system": {}, "inter": {}}
                                            for r in load}
        ids = list(by_id)
        for i in range(0, len(ids), 500):
            chunk = ids[i:i + 500]
            for r in session.execute(sa.select(P.c.trial_id, P.c.param_id, P.c.param_name, P.c.param_value,
                                               P.c.distribution_json).where(P.c.trial_id.in_(chunk))):
                by_id[r.trial_id]["params"].append(r)
            for r in session.execute(sa.select(V.c.trial_id, V.c.objective, V.c.value, V.c.value_type)
                                     .where(V.c.trial_id.in_(chunk))):
                by_id[r.trial_id]["values"][r.objective] = m.TrialValueModel.stored_repr_to_value(r.value,
                                                                                                 r.value_type)
            for table, slot in ((UA, "user"), (SA, "system")):
                for r in session.execute(sa.select(table.c.trial_id, table.c.key, table.c.value_json)
                                         .where(table.c.trial_id.in_(chunk))):
                    by_id[r.trial_id][slot][r.key] = json.loads(r.value_json)
            for r in session.execute(sa.select(IV.c.trial_id, IV.c.step, IV.c.intermediate_value,
                                               IV.c.intermediate_value_type).where(IV.c.trial_id.in_(chunk))):
                by_id[r.trial_id]["inter"][r.step] = m.TrialIntermediateValueModel.stored_repr_to_intermediate_value(
                    r.intermediate_value, r.intermediate_value_type)
    dists: dict = {}

    def dist(js):
        d = dists.get(js)
        if d is None:
            d = dists[js] = json_to_distribution(js)
        return d

    out = []
    for r in load:
        d = by_id[r.trial_id]
        params = sorted(d["params"], key=lambda p: p.param_id)
        values = [d["values"][k] for k in sorted(d["values"])] if d["values"] else None
        out.append(FrozenTrial(
            number=r.number, state=r.state, value=None, values=values,
            datetime_start=_local_naive(r.datetime_start), datetime_complete=_local_naive(r.datetime_complete),
            params={p.param_name: dist(p.distribution_json).to_external_repr(p.param_value) for p in params},
            distributions={p.param_name: dist(p.distribution_json) for p in params},
            user_attrs=d["user"], system_attrs=d["system"], intermediate_values=d["inter"], trial_id=r.trial_id))
    return out, len(rows) - len(load), last


def _local_naive(dt):
    from datetime import timezone

    return None if dt is None else dt.replace(tzinfo=timezone.utc).astimezone().replace(tzinfo=None)


def rdb_claim(storage, study_id: int, n: int, make_record) -> list[int]:
    import sqlalchemy as sa

    A = rdb_models().StudySystemAttributeModel.__table__
    with rdb_session(storage) as session:
        _rdb_lock_study(session, study_id)
        keys = session.execute(sa.select(A.c.key).where(A.c.study_id == study_id,
                                                        A.c.key.like(WORKER_KEY + "%"))).scalars().all()
        start = 1 + max((int(k[len(WORKER_KEY):]) for k in keys), default=-1)
        session.execute(sa.insert(A), [{"study_id": study_id, "key": f"{WORKER_KEY}{i}",
                                        "value_json": json.dumps(make_record(i))} for i in range(start, start + n)])
    return list(range(start, start + n))


def rdb_claim_key(storage, study_id: int, key: str, record: dict) -> dict | None:
    import sqlalchemy as sa

    A = rdb_models().StudySystemAttributeModel.__table__
    with rdb_session(storage) as session:
        _rdb_lock_study(session, study_id)
        held = session.execute(sa.select(A.c.value_json).where(A.c.study_id == study_id, A.c.key == key)).scalar()
        if held is not None:
            return json.loads(held)
        session.execute(sa.insert(A), [{"study_id": study_id, "key": key, "value_json": json.dumps(record)}])
    return None


def main(argv=None) -> int:
    """``python -m exodesign.optimize.storage salvage JOURNAL`` — see :func:`salvage_journal`."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m exodesign.optimize.storage")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sv = sub.add_parser("salvage", help="keep every readable record of a damaged journal (original kept aside)")
    sv.add_argument("journal")
    args = ap.parse_args(argv)
    try:
        res = salvage_journal(args.journal)
    except (StorageError, OSError) as e:
        print(f"error: {e}")
        return 2
    lines = res["dropped_lines"]
    shown = ", ".join(map(str, lines[:20])) + (f" … ({len(lines) - 20} more)" if len(lines) > 20 else "")
    print(f"{args.journal}: kept {res['kept']} record(s), dropped {res['dropped']} line(s) that cannot be replayed"
          + (f" (line {shown})" if lines else "")
          + (f"; the damaged original is {res['backup']}" if res["backup"] else ""))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
