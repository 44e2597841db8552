"""Damaged or unusable storage: a truncated or corrupted journal, an unwritable or full output
folder, an unreachable server — a clear error or a documented recovery, never silent loss."""
from __future__ import annotations

import json
import os
import random

import pytest

from exodesign.optimize.storage import (JournalCorruptError, StorageError, open_storage, salvage_journal)
from exodesign.optimize.workers import run_worker
from tests.optimize._synthetic import SyntheticProblem, synthetic_study

from ._helpers import assert_complete_exactly_once, key, run_child, stored_trials

pytestmark = pytest.mark.fast


def _first_run(run, budget=100, workers=2):
    code, out, err = run_child("launch", run, "--workers", workers, "--trials", budget, "--pop", 10)
    assert code == 0, err
    return {t.number: key(t) for t in stored_trials(run, None)}


@pytest.mark.slow
def test_truncated_journal_keeps_every_whole_record(tmp_path):
    """A journal cut at any byte (a copy cut short, a kill mid-append): resuming keeps every whole
    record, drops the partial one (logged in run.json) and completes the budget."""
    rng = random.Random(7)
    base = tmp_path / "base"
    _first_run(base)
    data = (base / "study.journal").read_bytes()
    header = data.index(b"\n", data.index(b"\n") + 1) + 1       # keep CREATE_STUDY + signature
    for i in range(3):
        run = tmp_path / f"cut{i}"
        run.mkdir()
        for f in ("run.json",):
            (run / f).write_bytes((base / f).read_bytes())
        cut = rng.randrange(header + 1, len(data) - 1)
        (run / "study.journal").write_bytes(data[:cut])
        whole = sum(json.loads(x)["op_code"] == 4 for x in data[:cut].split(b"\n")[:-1])  # trials in whole lines
        before = {t.number: key(t) for t in stored_trials(run, None)}
        assert len(before) == whole
        code, out, err = run_child("launch", run, "--workers", 2, "--trials", 150, "--pop", 10, "--resume")
        assert code == 0, err[-2000:]
        trials = stored_trials(run, None)
        assert_complete_exactly_once(trials, 150)
        assert all(key(trials[n]) == k for n, k in before.items())
        if not data[:cut].endswith(b"\n"):
            assert any("partial last record" in n for n in out["notes"])


@pytest.mark.slow
def test_corrupted_journal_is_a_clear_error_then_salvage_recovers(tmp_path):
    run = tmp_path / "run"
    before = _first_run(run)
    journal = run / "study.journal"
    lines = journal.read_bytes().split(b"\n")
    lines[40] = lines[40][:30] + b"\x00garbage\xff" + lines[40][45:]     # a damaged record in the middle
    journal.write_bytes(b"\n".join(lines))
    damaged = journal.read_bytes()
    # resume: one clear error naming the file, the record and the recovery; nothing changed
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 150, "--pop", 10, "--resume")
    assert code == 2
    assert "study.journal: line 41 (byte" in err and "damaged" in err and "salvage" in err, err[-1500:]
    assert journal.read_bytes() == damaged
    with pytest.raises(JournalCorruptError, match="line 41"):
        open_storage(f"journal:{journal}")
    # the documented recovery: salvage keeps every readable record, the damaged file is kept aside
    res = salvage_journal(journal)
    assert res["dropped"] == 1 and res["dropped_lines"] == [41] and res["kept"] == len(lines) - 2
    assert open(res["backup"], "rb").read() == damaged
    ops = [json.loads(x)["op_code"] if i != 40 else None for i, x in enumerate(lines[:-1])]
    assert ops[40 - 1] == 4 and ops[40 + 1] == 4              # (a trial record, between trial records)
    lost = sum(op == 4 for op in ops[:40])                   # trial number of the damaged record
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 150, "--pop", 10, "--resume")
    assert code == 0, err[-2000:]
    trials = stored_trials(run, None)
    assert_complete_exactly_once(trials, 150)
    # every other trial is there, unchanged except that the ones after the damaged one moved down by one
    survivors = [k[1:] for n, k in sorted(before.items()) if n != lost]
    assert [key(t)[1:] for t in trials[:len(survivors)]] == survivors


def test_salvage_refuses_what_it_cannot_do_safely(tmp_path):
    import optuna

    j = tmp_path / "j.journal"
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(j)))
    st = optuna.create_study(study_name="x", storage=storage)
    for _ in range(3):
        st.optimize(lambda t: t.suggest_float("a", 0, 1), n_trials=1)   # per-operation records (op 5, 6)
    lines = j.read_bytes().split(b"\n")
    lines[1] = b"{broken"
    j.write_bytes(b"\n".join(lines))
    before = j.read_bytes()
    with pytest.raises(StorageError, match="refers to trials by position"):
        salvage_journal(j)
    assert j.read_bytes() == before


@pytest.mark.slow
def test_unwritable_output_folder_fails_before_any_work():
    """No permission to write the run folder: a one-line StorageError naming it; nothing evaluated."""
    import shutil
    import tempfile

    top = tempfile.mkdtemp(prefix="exodesign-ro-")
    os.chmod(top, 0o755)
    run = os.path.join(top, "run")
    os.mkdir(run)
    os.chmod(run, 0o555)
    drop = []
    if os.geteuid() == 0:                       # root ignores permission bits: the child becomes nobody
        import pwd

        drop = ["--drop-to-uid", pwd.getpwnam("nobody").pw_uid]
    try:
        code, out, err = run_child("launch", run, "--workers", 2, "--trials", 40, "--pop", 10, *drop)
        assert code == 2, err[-2000:]
        line = err.strip().splitlines()[-1]
        assert line.startswith("error: ") and run in line and "Permission denied" in line, line
        assert sorted(os.listdir(run)) == []
    finally:
        os.chmod(run, 0o755)
        shutil.rmtree(top, ignore_errors=True)


@pytest.mark.slow
def test_full_output_folder_stores_nothing_partial_then_resumes(tmp_path):
    """The journal cannot grow (a full disk; here RLIMIT_FSIZE, so writes really fail mid-way):
    the generation being written is cut back out of the file, the error says so, every trial written
    before is intact, and --resume after freeing space completes the budget."""
    run = tmp_path / "run"
    before = _first_run(run, budget=60, workers=1)
    size = (run / "study.journal").stat().st_size
    limit = size + 5000                    # room for a bit less than one generation of 10 records
    code, out, err = run_child("launch", run, "--workers", 1, "--trials", 200, "--pop", 10, "--resume",
                               "--fsize-limit", limit)
    assert code == 2, err[-2000:]
    line = err.strip().splitlines()[-1]
    assert "EFBIG" in line and "NOT stored" in line and "intact" in line, line
    data = (run / "study.journal").read_bytes()
    assert data.endswith(b"\n") and len(data) <= limit               # no partial record of ours left
    mid = {t.number: key(t) for t in stored_trials(run, None)}
    assert all(mid[n] == k for n, k in before.items())
    assert json.loads((run / "run.json").read_text())["status"] == "failed"
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 200, "--pop", 10, "--resume")
    assert code == 0, err[-2000:]
    trials = stored_trials(run, None)
    assert_complete_exactly_once(trials, 200)
    assert all(key(trials[n]) == k for n, k in mid.items())


@pytest.mark.slow
def test_full_output_folder_with_several_workers(tmp_path):
    """Same with 2 workers: each fails cleanly (nothing partial), the launcher reports failure."""
    run = tmp_path / "run"
    _first_run(run, budget=40, workers=2)
    size = (run / "study.journal").stat().st_size
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 400, "--pop", 10, "--resume",
                               "--fsize-limit", size + 20000)
    assert code == 2 and "ended before the budget" in err, err[-2000:]
    assert (run / "study.journal").read_bytes().endswith(b"\n")
    n = len(stored_trials(run, None))
    assert 40 <= n < 400
    code, out, err = run_child("launch", run, "--workers", 2, "--trials", 400, "--pop", 10, "--resume")
    assert code == 0, err[-2000:]
    assert_complete_exactly_once(stored_trials(run, None), 400)


def test_unreachable_postgres_is_a_clear_error(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"postgresql://postgres@127.0.0.1:{port}/x"
    with pytest.raises(StorageError, match=f"storage {url}: cannot"):
        run_worker(synthetic_study(trials=20), SyntheticProblem(), url)
