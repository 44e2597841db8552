"""Fast checks of the pieces: seeds, the shared journal lock, atomic journal commits, corruption errors."""
from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import optuna
import pytest
from optuna.distributions import FloatDistribution

from exodesign.optimize.storage import (BatchedJournalFileBackend, JournalCorruptError, SharedJournalLock, SharedStore,
                                        StorageError, open_storage)
from exodesign.optimize.workers import is_shared_url, worker_seed, workers_mode

pytestmark = pytest.mark.fast


def test_worker_seeds_are_seedsequence_spawns():
    assert worker_seed(7, 3) == int(np.random.SeedSequence(7, spawn_key=(3,)).generate_state(1, np.uint32)[0])
    seeds = [worker_seed(7, k) for k in range(64)]
    assert len(set(seeds)) == 64 and seeds == [worker_seed(7, k) for k in range(64)]
    assert worker_seed(8, 0) != worker_seed(7, 0)


def test_workers_mode(tmp_path):
    assert workers_mode(tmp_path, None, None, False) is None                  # the single-process runner
    assert workers_mode(tmp_path, None, 3, False) == 3
    assert workers_mode(tmp_path, "postgresql://h/db", None, False) == 1
    assert workers_mode(tmp_path, f"journal:{tmp_path}/j", None, False) is None
    (tmp_path / "run.json").write_text(json.dumps({"mode": "workers"}))
    assert workers_mode(tmp_path, None, None, True) == 1
    assert is_shared_url("sqlite:///x.db") and not is_shared_url("journal:/x")


def test_shared_journal_lock_excludes_and_breaks_a_dead_holders_lock(tmp_path):
    j = tmp_path / "j.journal"
    j.touch()
    a, b = SharedJournalLock(j), SharedJournalLock(j)
    a.acquire()
    got = []
    t = threading.Thread(target=lambda: (b.acquire(), got.append(time.monotonic())))
    t0 = time.monotonic()
    t.start()
    time.sleep(0.3)
    assert not got                                     # excluded while a holds it
    a.release()
    t.join(5)
    assert got and got[0] - t0 >= 0.3
    b.release()
    # a symlink left behind (its writer was killed): removed once older than the stale age
    os.symlink(str(j), str(j) + ".lock")
    old = time.time() - 10
    os.utime(str(j) + ".lock", (old, old), follow_symlinks=False)
    c = SharedJournalLock(j)
    c.acquire()
    assert any("stale journal lock" in n for n in c.notes)      # broken by the stale-age rule (its note)
    c.release()
    assert not os.path.lexists(str(j) + ".lock")


def _trial(i):
    return optuna.trial.create_trial(params={"x": i / 1000}, distributions={"x": FloatDistribution(0, 1)},
                                     values=[float(i)], user_attrs={"generation": 0})


def test_journal_commit_counts_and_cuts_at_the_budget(tmp_path):
    url = f"journal:{tmp_path / 'j.journal'}"
    h1, h2 = open_storage(url, shared=True), open_storage(url, shared=True)
    st = optuna.create_study(study_name="s", storage=h1.storage)
    s1, s2 = SharedStore(h1, st._study_id), SharedStore(h2, st._study_id)
    assert s1.commit([_trial(i) for i in range(6)], budget=10) == list(range(6))
    assert s2.commit([_trial(i) for i in range(6)], budget=10) == [6, 7, 8, 9]     # sees s1's 6
    assert s1.commit([_trial(0)], budget=10) == []
    lines = (tmp_path / "j.journal").read_bytes().splitlines()
    assert [json.loads(x)["op_code"] for x in lines] == [0] + [4] * 10            # one record per trial
    # readable by optuna's own backend
    plain = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(tmp_path / "j.journal")))
    assert len(optuna.load_study(study_name="s", storage=plain).trials) == 10
    assert s1.claim_workers(2, lambda k: {"k": k}) == [0, 1] and s2.claim_workers(1, lambda k: {"k": k}) == [2]
    assert sorted(s1.worker_records()) == [0, 1, 2]


def test_a_damaged_record_is_a_clear_error(tmp_path):
    j = tmp_path / "study.journal"
    j.write_bytes(b'{"op_code":0,"worker_id":"w","study_name":"s","directions":[1]}\n{not json}\n')
    with pytest.raises(JournalCorruptError) as e:
        open_storage(f"journal:{j}")
    msg = str(e.value)
    assert "study.journal: line 2 (byte 64) is not a journal record" in msg and "salvage" in msg
    assert isinstance(e.value, StorageError)


def test_a_failed_batch_makes_the_backend_unusable(tmp_path):
    """After a batch that the JournalStorage replayed but that was not written, nothing is read
    from that (now wrong) state: every later use raises."""
    b = BatchedJournalFileBackend(tmp_path / "j")
    with pytest.raises(RuntimeError):
        with b.locked_batch():
            b.append_logs([{"op_code": 0, "x": 1}])
            raise RuntimeError("boom")
    assert (tmp_path / "j").read_bytes() == b""
    with pytest.raises(StorageError, match="abandoned"):
        list(b.read_logs(0))


class _LockThatCannotBeRemoved:
    """optuna's symlink lock when its folder turned read-only: release raises RuntimeError."""

    def acquire(self):
        return True

    def release(self):
        raise RuntimeError("Error: did not possess lock")


def test_a_lock_that_cannot_be_removed_is_an_oserror_naming_it(tmp_path):
    import errno

    b = BatchedJournalFileBackend(tmp_path / "j", lock_obj=_LockThatCannotBeRemoved())
    with pytest.raises(OSError) as e:
        with b.locked():
            pass
    assert e.value.filename == str(tmp_path / "j") + ".lock" and e.value.errno in (errno.EIO, errno.EACCES, errno.EROFS)
    with pytest.raises(OSError, match="the journal lock could not be removed"):
        with b.locked_batch():
            pass
    # an error inside the block is the one raised, not the lock's
    with pytest.raises(ZeroDivisionError):
        with b.locked():
            1 / 0
