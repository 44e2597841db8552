"""optuna journal records of finished trials, written by exodesign (public optuna API only).

One finished trial is ONE create-trial record (``op_code`` 4) carrying its state, values,
datetimes, params, distributions, user and system attrs — what optuna's
``JournalStorage.create_new_trial(template_trial=…)`` writes, minus what its replay defaults
anyway (``value`` when ``values`` is given, empty ``intermediate_values``), with the
distributions in optuna's abbreviated JSON (``{"type":"float","low":…,"high":…}``, which
``optuna.distributions.json_to_distribution`` reads back to the same distribution) and no
spaces. ``optuna.load_study(storage=JournalStorage(JournalFileBackend(path)))`` reads every
trial, its values, named constraints and params as exodesign wrote them (tested).

Bytes per trial of the default study (28 params, 3 objectives, 21 constraints): see
``docs/optimize_runner.md`` (the distributions are the biggest part: optuna's format repeats
them in every trial record).
"""
from __future__ import annotations

import json
from datetime import timezone
from typing import Any

from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

#: The ``worker_id`` of exodesign's records. optuna uses it only to recognise the records of its
#: own process (a RUNNING trial it owns); ours are finished and never any optuna process's.
WORKER_ID = "exodesign"

_dumps = json.JSONEncoder(separators=(",", ":")).encode
_DIST_CACHE: dict = {}
_FRAGMENT_CACHE: dict = {}


def compact_distribution_json(d) -> str:
    """optuna's abbreviated distribution JSON (``json_to_distribution`` reads it back equal)."""
    js = _DIST_CACHE.get(d)
    if js is not None:
        return js
    if isinstance(d, CategoricalDistribution):
        obj: dict[str, Any] = {"type": "categorical", "choices": list(d.choices)}
    elif isinstance(d, (FloatDistribution, IntDistribution)):
        obj = {"type": "float" if isinstance(d, FloatDistribution) else "int", "low": d.low, "high": d.high}
        if d.step is not None and not (isinstance(d, IntDistribution) and d.step == 1):
            obj["step"] = d.step
        if d.log:
            obj["log"] = True
    else:  # pragma: no cover — optuna's old distribution classes are converted by create_trial
        from optuna.distributions import distribution_to_json

        js = distribution_to_json(d)
        _DIST_CACHE[d] = js
        return js
    js = _dumps(obj)
    _DIST_CACHE[d] = js
    return js


def _fragment(dists: dict) -> str:
    key = id(dists)
    hit = _FRAGMENT_CACHE.get(key)
    if hit is not None and hit[0] is dists:
        return hit[1]
    frag = _dumps({k: compact_distribution_json(d) for k, d in dists.items()})
    if len(_FRAGMENT_CACHE) > 64:
        _FRAGMENT_CACHE.clear()
    _FRAGMENT_CACHE[key] = (dists, frag)
    return frag


def iso_utc(dt) -> str | None:
    return None if dt is None else dt.astimezone(timezone.utc).isoformat(timespec="microseconds")


_ISO: dict = {}


def _iso(dt) -> str | None:
    hit = _ISO.get(dt)
    if hit is None:
        if len(_ISO) > 4096:
            _ISO.clear()
        hit = _ISO[dt] = iso_utc(dt)
    return hit


_FLOAT_DISTS: dict = {}


def _all_float(dists: dict) -> bool:
    """Whether every distribution is a FloatDistribution (internal repr == the value)."""
    key = id(dists)
    hit = _FLOAT_DISTS.get(key)
    if hit is not None and hit[0] is dists:
        return hit[1]
    ok = all(d.__class__ is FloatDistribution for d in dists.values())
    if len(_FLOAT_DISTS) > 64:
        _FLOAT_DISTS.clear()
    _FLOAT_DISTS[key] = (dists, ok)
    return ok


def trial_line(t, study_id: int, worker_id: str = WORKER_ID) -> tuple[bytes, tuple]:
    """(one journal line for the finished FrozenTrial ``t`` in study ``study_id``, (start, complete)
    ISO timestamps as written)."""
    start, complete = _iso(t.datetime_start), _iso(t.datetime_complete)
    dists = t.distributions
    if _all_float(dists):
        params = t.params
    else:
        params = {k: dists[k].to_internal_repr(v) for k, v in t.params.items()}
    log = {"op_code": 4, "worker_id": worker_id, "study_id": int(study_id), "datetime_start": start,
           "datetime_complete": complete, "state": int(t.state), "values": t.values, "distributions": 0,
           "params": params, "user_attrs": t.user_attrs, "system_attrs": t.system_attrs}
    if t.intermediate_values:
        log["intermediate_values"] = {str(k): v for k, v in t.intermediate_values.items()}
    # the distributions (the same for every trial of a run) are encoded once: spliced in here —
    # the first '"distributions":0' is ours (only the fixed fields above precede it)
    line = _dumps(log).replace('"distributions":0', '"distributions":' + _fragment(dists), 1) + "\n"
    return line.encode("utf-8"), (start, complete)

