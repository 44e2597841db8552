"""Damage in a journal, and study values that used to end in a traceback.

A journal line that is JSON but not a whole record (``{"op_code": 4}``) is refused before optuna
replays it — one line naming the file, the line and the salvage command from ``report`` and
``--resume`` — and ``salvage`` drops it (saying how many lines, in one line). A negative seed and a
NUL byte in a path are refused by the study model, naming the field.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
import yaml

from exodesign.optimize import storage as storage_mod
from exodesign.optimize.storage import (BatchedJournalFileBackend, JournalCorruptError, journal_record_problem,
                                        open_storage, salvage_journal)
from exodesign.study import study_from_dict

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

TINY = {
    "format": "exodesign-study/1",
    "name": "damage",
    "population": {"subjects": ["wbds-walk-s0[1-2]", "fukuchi-run-g01s0[1-2]"]},
    "design_space": {"variables": [{"muscles": "all", "points": ["origin", "insertion"],
                                    "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.03]}]},
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "optimizer": {"population_size": 8, "trials": 16, "seed": 3, "polish": "none"},
}

#: Lines that are JSON but that optuna's replay cannot take (the first: the issue's KeyError 'study_id').
NOT_RECORDS = {
    "create_trial_without_study": '{"op_code": 4, "worker_id": "x"}',
    "create_trial_without_start": '{"op_code": 4, "worker_id": "x", "study_id": 0}',
    "params_without_distributions": '{"op_code": 4, "worker_id": "x", "study_id": 0, "datetime_start": null, '
                                    '"params": {"a": 0.5}}',
    "study_attr_not_one": '{"op_code": 2, "worker_id": "x", "study_id": 0, "user_attr": {}}',
    "state_without_values": '{"op_code": 6, "worker_id": "x", "trial_id": 0, "state": 1}',
    "unknown_op": '{"op_code": 99, "worker_id": "x"}',
    "a_list": "[1, 2, 3]",
    "bad_time": '{"op_code": 4, "worker_id": "x", "study_id": 0, "datetime_start": "yesterday"}',
}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A finished 16-trial run of a tiny study (its folder; copy it before damaging it)."""
    root = tmp_path_factory.mktemp("damage")
    study = root / "damage.yaml"
    study.write_text(yaml.safe_dump(TINY))
    r = run_cli("optimize", study, "--out", root / "run", "--quiet", "--no-figures", cwd=root)
    assert r.returncode in (0, 3), r.stderr
    return root


def _damaged_copy(tiny_run: Path, tmp_path: Path, line: str, at: int = 5) -> tuple[Path, Path]:
    shutil.copy(tiny_run / "damage.yaml", tmp_path / "damage.yaml")
    run = tmp_path / "run"
    shutil.copytree(tiny_run / "run", run)
    lines = (run / "study.journal").read_bytes().split(b"\n")
    lines.insert(at, line.encode())
    (run / "study.journal").write_bytes(b"\n".join(lines))
    return tmp_path / "damage.yaml", run


# ---- the record check ------------------------------------------------------------------------------
def _optuna_journal(path: Path) -> list[dict]:
    """A journal written by plain optuna (its own backend, one record per operation): op codes 0-9."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(path)))
    st = optuna.create_study(study_name="plain", storage=storage)
    st.set_user_attr("u", 1)
    storage.set_study_system_attr(st._study_id, "s", [1, 2])

    def f(t):
        t.set_user_attr("k", "v")
        storage.set_trial_system_attr(t._trial_id, "sys", 2)
        t.report(0.5, 1)
        return t.suggest_float("a", 0, 1) + (t.suggest_categorical("c", ["x", "y"]) == "x")

    st.optimize(f, n_trials=3)
    st.add_trial(optuna.trial.create_trial(params={"a": 0.2}, distributions={"a": optuna.distributions.FloatDistribution(0, 1)},
                                           value=1.0, user_attrs={"n": 1}, intermediate_values={0: 0.1}))
    optuna.create_study(study_name="gone", storage=storage, directions=["minimize", "maximize"])
    optuna.delete_study(study_name="gone", storage=storage)
    return [json.loads(x) for x in path.read_bytes().splitlines()]


def test_every_record_optuna_and_exodesign_write_passes(tmp_path, tiny_run):
    logs = _optuna_journal(tmp_path / "plain.journal")
    assert {log["op_code"] for log in logs} >= set(range(10))
    assert [journal_record_problem(log) for log in logs] == [None] * len(logs)
    ours = [json.loads(x) for x in (tiny_run / "run" / "study.journal").read_bytes().splitlines()]
    assert [journal_record_problem(log) for log in ours] == [None] * len(ours)
    assert journal_record_problem({"op_code": 10}) is None            # optuna skips it


@pytest.mark.parametrize("op", range(10))
def test_a_record_missing_what_its_op_code_needs_is_named(tmp_path, op):
    logs = [log for log in _optuna_journal(tmp_path / "plain.journal") if log["op_code"] == op]
    for key in sorted(set(logs[0]) - {"op_code"}):
        log = {k: v for k, v in logs[0].items() if k != key}
        optional = op == 4 and key not in ("worker_id", "study_id", "datetime_start")
        problem = journal_record_problem(log)
        assert (problem is None) == optional, (op, key, problem)
        if problem is not None:
            assert f"op_code {op}" in problem, problem


@pytest.mark.parametrize("kind", sorted(NOT_RECORDS))
def test_a_line_that_is_json_but_no_record_is_a_clear_error(tmp_path, kind):
    j = tmp_path / "study.journal"
    good = _optuna_journal(j)             # per-operation records: a bad line can be salvaged only at the end
    with open(j, "ab") as f:
        f.write(NOT_RECORDS[kind].encode() + b"\n")
    n = len(good) + 1
    with pytest.raises(JournalCorruptError) as e:
        open_storage(f"journal:{j}")
    msg = str(e.value)
    assert f"{j}: line {n} (byte" in msg and f"storage salvage {j}" in msg and "\n" not in msg, msg
    res = salvage_journal(j)
    assert res["dropped"] == 1 and res["dropped_lines"] == [n] and res["kept"] == len(good)
    assert len(optuna.load_study(study_name="plain", storage=open_storage(f"journal:{j}").storage).trials) == 4


def test_what_optuna_still_cannot_replay_names_its_line(tmp_path, monkeypatch):
    """The check is the first guard; an exception of optuna's replay is still one error naming the line."""
    j = tmp_path / "study.journal"
    _optuna_journal(j)
    lines = j.read_bytes().split(b"\n")
    lines.insert(2, b'{"op_code": 2, "worker_id": "x", "study_id": 0}')
    j.write_bytes(b"\n".join(lines))
    monkeypatch.setattr(storage_mod, "journal_record_problem", lambda log: None)
    with pytest.raises(JournalCorruptError, match=r"line 3 \(byte \d+\) is not a journal record \(optuna cannot replay "
                                                  r"it: KeyError"):
        open_storage(f"journal:{j}")


def test_a_text_file_is_not_a_journal_and_no_salvage_is_offered(tmp_path):
    t = tmp_path / "notes.txt"
    t.write_text("my notes\n")
    with pytest.raises(JournalCorruptError) as e:
        open_storage(f"journal:{t}")
    assert "line 1" in str(e.value) and "not an optuna journal file" in str(e.value)
    assert "salvage" not in str(e.value).split("which no salvage recovers")[1]


def test_the_backend_reads_a_whole_journal_and_stops_at_the_bad_line(tmp_path):
    j = tmp_path / "j"
    _optuna_journal(j)
    n = len(j.read_bytes().splitlines())
    with open(j, "ab") as f:
        f.write(b'{"op_code": 4, "worker_id": "x"}\n')
    b = BatchedJournalFileBackend(j)
    got = []
    with pytest.raises(JournalCorruptError, match=f"line {n + 1} "):
        for log in b.read_logs(0):
            got.append(log)
    assert len(got) == n


# ---- the real CLI ------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["report", "resume"])
def test_report_and_resume_on_a_damaged_journal_are_one_line(tiny_run, tmp_path, command):
    study, run = _damaged_copy(tiny_run, tmp_path, NOT_RECORDS["create_trial_without_study"])
    before = (run / "study.journal").read_bytes()
    if command == "report":
        r = run_cli("report", run, cwd=tmp_path)
    else:
        r = run_cli("optimize", study, "--out", run, "--resume", "--trials", "24", "--quiet", "--no-figures",
                    cwd=tmp_path)
    line = assert_one_line_error(r, f"{run / 'study.journal'}", "line 6 (byte",
                                 f"python -m exodesign.optimize.storage salvage {run / 'study.journal'}")
    assert "KeyError" not in line
    assert (run / "study.journal").read_bytes() == before            # nothing changed


def test_salvage_drops_the_line_in_one_line_then_the_run_goes_on(tiny_run, tmp_path):
    study, run = _damaged_copy(tiny_run, tmp_path, NOT_RECORDS["create_trial_without_study"])
    r = subprocess.run([sys.executable, "-m", "exodesign.optimize.storage", "salvage", str(run / "study.journal")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stderr == "" and len(r.stdout.splitlines()) == 1, (r.stdout, r.stderr)
    assert "dropped 1 line(s) that cannot be replayed (line 6)" in r.stdout, r.stdout
    r = run_cli("optimize", study, "--out", run, "--resume", "--trials", "24", "--quiet", "--no-figures", cwd=tmp_path)
    assert r.returncode in (0, 3), r.stderr
    assert json.loads((run / "metadata.json").read_text())["n_trials"] == 24


# ---- seeds and NUL bytes in the study model -----------------------------------------------------------
@pytest.mark.parametrize("field", ["optimizer.seed", "robustness.seed", "holdout.seed",
                                   "population.resample.seed"])
def test_a_negative_seed_is_refused_naming_the_field(field):
    d = json.loads(json.dumps(TINY))
    block, key = field.rsplit(".", 1)
    target = d
    for part in block.split("."):
        target = target.setdefault(part, {})
    if block == "population.resample":
        target.update(n=10, height_mean_m=1.7, height_sd_m=0.05)
    target[key] = -1
    with pytest.raises(Exception) as e:
        study_from_dict(d, "s.yaml")
    assert str(e.value).startswith(f"s.yaml: {field}: ") and "greater than or equal to 0" in str(e.value)


def test_a_negative_seed_with_fit_draws_is_one_line_not_a_traceback(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**TINY, "optimizer": {**TINY["optimizer"], "seed": -1},
                                    "robustness": {"draws": 4}}))
    assert_one_line_error(run_cli("optimize", path, "--out", tmp_path / "run", "--quiet"), "s.yaml",
                          "optimizer.seed", "greater than or equal to 0")
    assert not (tmp_path / "run").exists()
    r = run_cli("optimize", tmp_path / "nothing.yaml", "--seed", "-1")
    assert_one_line_error(r, "--seed", "-1")


@pytest.mark.parametrize("field", ["output", "storage", "design_space.base", "assistance.tables.walking",
                                   "population.files.0.paths.0", "population.files.0.grf"])
def test_a_nul_byte_in_a_path_is_refused_naming_the_field(field):
    d = json.loads(json.dumps(TINY))
    d["population"]["files"] = [{"paths": ["me.csv"], "gait": "walking", "height_m": 1.7}]
    d["assistance"] = {"tables": {"walking": "asked.csv"}}
    parts = field.split(".")
    target = d
    for p in parts[:-1]:
        target = target[int(p)] if p.isdigit() else target.setdefault(p, {})
    last = int(parts[-1]) if parts[-1].isdigit() else parts[-1]
    target[last] = "runs/a\x00b"
    with pytest.raises(Exception) as e:
        study_from_dict(d, "s.yaml")
    assert str(e.value) == f"s.yaml: {field}: holds a NUL byte (\\0): no file name can hold one"


def test_a_nul_byte_in_output_is_one_line_from_the_cli(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**TINY, "output": "runs/a\x00b"}))     # YAML writes it as "\0"
    assert "\\0" in path.read_text()
    for command in ("validate", "optimize"):
        assert_one_line_error(run_cli(command, path, cwd=tmp_path), "s.yaml", "output", "NUL byte")
    assert not (tmp_path / "runs").exists()
