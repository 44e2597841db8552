"""optuna's private names: used here and nowhere else in exodesign.

Tested on optuna ``OPTUNA_TESTED`` (``pyproject.toml`` pins the same range;
``tests/unit/test_optuna_private.py`` fails when the installed optuna is outside it, and when a
private optuna name appears in any other module of the package). What is used, and why:

* ``Study._storage`` / ``Study._study_id`` / ``FrozenTrial._trial_id`` — the storage, study and
  trial ids an optuna ``Study`` hides (:func:`study_storage`, :func:`study_id`, :func:`trial_id`);
* ``optuna.study._tell._tell_with_warning`` — ``Study.tell`` without deep-copying the finished
  trial it returns (:func:`tell`; falls back to ``Study.tell``);
* ``JournalStorage._replay_result`` / ``_thread_lock`` / ``_sync_with_backend`` and the fields of
  ``JournalStorageReplayResult`` — :func:`journal_append_trials` writes finished trials as
  optuna's own create-trial records and puts the same ``FrozenTrial`` objects into the storage's
  replay state (what optuna would build by replaying those lines), so a generation costs one
  append and no replay;
* ``optuna.storages._rdb.models`` / ``_rdb.storage._create_scoped_session`` — optuna's RDB
  tables and transactions (:func:`rdb_models`, :func:`rdb_session`), for the bulk reads and
  writes of :mod:`exodesign.optimize.storage` (trials, the worker registry, chunk claims).
"""
from __future__ import annotations

import copy
from collections.abc import Callable
from datetime import datetime
from typing import Any

#: The optuna releases the private uses of this module were tested on; ``pyproject.toml`` pins the
#: same range and ``tests/unit/test_optuna_private.py`` fails on any other installed optuna.
OPTUNA_TESTED = ">=5.1,<5.2"

_tell_with_warning: Callable[..., Any] | None
try:  # Study.tell without the deep copy of the returned trial
    from optuna.study._tell import _tell_with_warning
except ImportError:  # pragma: no cover
    _tell_with_warning = None


def study_storage(study):
    """The storage of an ``optuna.Study`` (``Study._storage``)."""
    return study._storage


def study_id(study) -> int:
    """The storage id of an ``optuna.Study`` (``Study._study_id``)."""
    return study._study_id


def trial_id(trial) -> int:
    """The storage id of a ``FrozenTrial`` (``FrozenTrial._trial_id``)."""
    return trial._trial_id


def tell(study, trial, values=None, state=None) -> None:
    """``Study.tell`` without the deep copy of the finished trial it returns (optuna's internal
    ``_tell_with_warning``; the public ``Study.tell`` if that moves)."""
    if _tell_with_warning is not None:
        _tell_with_warning(study=study, trial=trial, value_or_values=values, state=state, skip_if_finished=False)
    else:  # pragma: no cover
        study.tell(trial, values, state=state)


# ---- samplers ----------------------------------------------------------------------------------
def keep_ga_attr_names(cls, base) -> None:
    """``BaseGASampler.__init_subclass__`` names a GA sampler's system attrs after the subclass
    (``_GENERATION_KEY``, ``_PARENT_CACHE_KEY_PREFIX``); give subclass ``cls`` the names of
    optuna's ``base`` so the stored study stays readable (and continuable) by the stock sampler."""
    cls._GENERATION_KEY = base._GENERATION_KEY
    cls._PARENT_CACHE_KEY_PREFIX = base._PARENT_CACHE_KEY_PREFIX


def ga_generation_key(sampler) -> str:
    """The system attr of a GA sampler's generation (``BaseGASampler._get_generation_key``)."""
    return sampler._get_generation_key()


def tpe_is_multivariate(sampler, study) -> bool:
    """Whether a ``TPESampler`` samples jointly for this study (``TPESampler._is_multivariate``)."""
    return sampler._is_multivariate(study)


# ---- the journal: append finished trials without replaying them --------------------------------
def _replayed_time(iso: str | None):
    """A journal timestamp as optuna's replay turns it into a FrozenTrial datetime."""
    return None if iso is None else datetime.fromisoformat(iso).astimezone().replace(tzinfo=None)


def journal_append_trials(storage, backend, sid: int, trials: list, worker_id: str, expect: int | None = None,
                          on_mismatch=None) -> list[int]:
    """Append finished trials to study ``sid`` of a ``JournalStorage`` over our
    ``BatchedJournalFileBackend``; their numbers. The caller holds the journal lock
    (``backend.locked()``) and the storage has replayed the whole file (``get_all_trials``).

    The lines are optuna's create-trial records (:func:`exodesign.optimize.journal.trial_line`);
    the storage's replay state gets the FrozenTrials optuna would build from them (ids, numbers,
    datetimes as replayed). If the replay state is not where the file is (someone else read or
    wrote through this storage object meanwhile), the lines are replayed the ordinary way.
    ``expect``: the number of trials the study must hold before the append, else
    ``on_mismatch(n)`` is raised (another process writing to it) and nothing is written."""
    from .journal import trial_line

    with storage._thread_lock:
        storage._sync_with_backend()
        rr = storage._replay_result
        ids = rr._study_id_to_trial_ids[sid]
        n0 = len(ids)
        if expect is not None and n0 != expect:
            raise on_mismatch(n0)
        if not trials:
            return []
        lines, isos = [], []
        for t in trials:
            line, iso = trial_line(t, sid, worker_id)
            lines.append(line)
            isos.append(iso)
        aligned = rr.log_number_read == backend.n_lines
        backend.append_locked(b"".join(lines), len(lines))
        if not aligned or backend.n_lines != rr.log_number_read + len(lines):
            storage._sync_with_backend()           # the ordinary way
            return list(range(n0, n0 + len(trials)))
        times: dict = {}
        for t, (start, complete) in zip(trials, isos):
            tid = len(rr._trials)
            ft = copy.copy(t)              # what replaying the line gives; the dicts are shared, never changed
            ft.number = len(ids)
            ft._trial_id = tid
            for iso in (start, complete):
                if iso not in times:
                    times[iso] = _replayed_time(iso)
            ft.datetime_start, ft.datetime_complete = times[start], times[complete]
            rr._trials[tid] = ft
            ids.append(tid)
            rr._trial_id_to_study_id[tid] = sid
        rr.log_number_read += len(lines)
    return list(range(n0, n0 + len(trials)))


# ---- RDB: optuna's schema ------------------------------------------------------------------------
def rdb_models():
    """optuna's SQLAlchemy models (``optuna.storages._rdb.models``): the tables of its RDB schema."""
    from optuna.storages._rdb import models

    return models


def rdb_session(storage):
    """A transaction on an ``RDBStorage`` (``optuna.storages._rdb.storage._create_scoped_session``:
    commits at the end, rolls back and raises ``StorageInternalError`` on a database error)."""
    from optuna.storages._rdb.storage import _create_scoped_session

    return _create_scoped_session(storage.scoped_session)
