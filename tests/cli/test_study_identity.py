"""One study, one problem: a resume or a joining worker whose study is another problem is refused in
one line naming the first differing field; what may change (budget, time limit, workers) is accepted.

The identity is the problem's fingerprint (``exodesign.optimize.fronts.problem_fingerprint``) stored
with the study (``exodesign`` user attr, ``problem``) and compared by ``loop.check_signature``.
"""
from __future__ import annotations

import copy
import shutil
from pathlib import Path

import optuna
import pytest
import yaml

from .helpers import WALKING, assert_one_line_error, run_cli, snapshot

pytestmark = pytest.mark.fast

STUDIES = Path(__file__).resolve().parents[2] / "studies"
#: What every refusal says may change instead.
MAY_CHANGE = "budget, time limit and workers may change on resume; start a new run for another problem"


def _base() -> dict:
    """walking_only on three wearers, with fit draws and a contraction limit: 20 trials in seconds."""
    d = yaml.safe_load((STUDIES / "walking_only.yaml").read_text())
    d["name"] = "identity"
    d["population"]["subjects"] = list(WALKING)
    d["limits"]["max_contraction"] = 0.25
    d["robustness"] = {"draws": 8}
    d["optimizer"].update(trials=20, population_size=10, seed=1)
    return d


def _write(path: Path, d: dict) -> Path:
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def _changed(**changes) -> dict:
    """The base study with ``a__b=value`` set (``a.b``)."""
    d = copy.deepcopy(_base())
    for dotted, v in changes.items():
        t = d
        keys = dotted.split("__")
        for k in keys[:-1]:
            t = t.setdefault(k, {})
        t[keys[-1]] = v
    return d


def _optimize(study, run, *more):
    return run_cli("optimize", study, "--out", run, "--quiet", "--no-figures", *more)


def _stored_trials(run: Path, name: str = "identity") -> int:
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run / "study.journal")))
    return len(optuna.load_study(study_name=name, storage=storage).get_trials())


@pytest.fixture(scope="module")
def started(tmp_path_factory):
    """A finished 20-trial run of the base study: (its study file, its run folder)."""
    root = tmp_path_factory.mktemp("identity")
    study = _write(root / "identity.yaml", _base())
    run = root / "run"
    r = _optimize(study, run)
    assert r.returncode in (0, 3), r.stderr
    return study, run


def _copy(run: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "run"
    shutil.copytree(run, dest)
    return dest


# ---- refused -------------------------------------------------------------------------------------
@pytest.mark.parametrize("changes, shown", [
    ({"limits__max_contraction": 0.10}, "limits.max_contraction: 0.25 → 0.1"),
    ({"margins__contraction_points": 5.0}, "margins.contraction_points: 3.0 → 5.0"),
    ({"robustness__draws": 16}, "robustness.draws: 8 → 16"),
    ({"population__adults_only": False}, "population.adults_only: true → false"),
    ({"design_space__tendon": "per_subject"}, 'design_space.tendon: "standing" → "per_subject"'),
], ids=["limit", "margin", "draws", "population", "tendon"])
def test_a_resume_of_another_problem_is_refused_naming_the_field(started, tmp_path, changes, shown):
    _, run = started
    before = snapshot(run)
    study = _write(tmp_path / "identity.yaml", _changed(**changes))
    r = _optimize(study, run, "--resume")
    assert_one_line_error(r, "'identity'", "another problem", shown, MAY_CHANGE)
    assert snapshot(run) == before                # the run is untouched: storage, run.json, resolved study


def test_a_worker_of_another_problem_is_refused(started, tmp_path):
    """The 840-of-1,200 case: a copy of the study with only a limit changed joins the run's storage."""
    _, run = started
    before = snapshot(run)
    study = _write(tmp_path / "identity.yaml", _changed(limits__max_contraction=0.10))
    r = run_cli("worker", study, "--storage", f"journal:{run / 'study.journal'}", "--trials", "40", "--quiet")
    assert_one_line_error(r, "another problem", "limits.max_contraction: 0.25 → 0.1", MAY_CHANGE)
    assert snapshot(run) == before and _stored_trials(run) == 20


@pytest.mark.slow
def test_the_deterministic_mode_stores_and_checks_the_identity_too(tmp_path):
    study = _write(tmp_path / "identity.yaml", _base())
    run = tmp_path / "run"
    r = _optimize(study, run, "--deterministic")
    assert r.returncode in (0, 3), r.stderr
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run / "study.journal")))
    stored = optuna.load_study(study_name="identity", storage=storage).user_attrs["exodesign"]
    assert stored["deterministic"] is True
    assert stored["problem"]["fields"]["margins.torque_safety_factor"] == 1.25
    _write(study, _changed(margins__torque_safety_factor=1.5))
    r = _optimize(study, run, "--resume")          # the recorded mode: deterministic
    assert_one_line_error(r, "another problem", "margins.torque_safety_factor: 1.25 → 1.5", MAY_CHANGE)


def test_a_run_stored_by_an_older_exodesign_is_refused(started, tmp_path):
    """Its record has no fingerprint: whether limits, margins or wearers are the same cannot be told."""
    study, run = started
    run = _copy(run, tmp_path)
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run / "study.journal")))
    persistent = optuna.load_study(study_name="identity", storage=storage)
    older = {k: v for k, v in persistent.user_attrs["exodesign"].items() if k != "problem"}
    persistent.set_user_attr("exodesign", older)
    del storage, persistent
    r = _optimize(study, run, "--resume")
    assert_one_line_error(r, "'identity'", "older exodesign", "cannot be continued", "start a new run")


# ---- accepted ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_resume_with_another_budget_time_limit_and_description_continues(started, tmp_path):
    _, run = started
    run = _copy(run, tmp_path)
    study = _write(tmp_path / "identity.yaml", _changed(optimizer__trials=30, optimizer__time_budget_s=600,
                                                        description="more trials"))
    r = _optimize(study, run, "--resume")
    assert r.returncode in (0, 3), r.stderr
    assert _stored_trials(run) == 30


def test_a_worker_through_the_run_folder_is_the_same_problem(started, tmp_path):
    """``exodesign worker RUN_DIR`` reads study.resolved.yaml (defaults filled, paths absolute): the same
    fingerprint as the study file the run was started with."""
    _, run = started
    run = _copy(run, tmp_path)
    r = run_cli("worker", run, "--trials", "30", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "stored 10 trial(s)" in r.stdout, r.stdout
    assert _stored_trials(run) == 30


def test_the_fingerprint_leaves_out_what_may_change_and_names_what_may_not(tmp_path):
    from exodesign.optimize.fronts import first_difference
    from exodesign.optimize.loop import problem_identity
    from exodesign.optimize.problem import EVALUATION_VERSION
    from exodesign.optimize.setup import build_problem
    from exodesign.study import load_study

    def identity(d):
        study, folder = load_study(_write(tmp_path / "s.yaml", d))
        return problem_identity(build_problem(study, folder))

    base = identity(_base())
    fields = base["fields"]
    assert fields["evaluation_version"] == EVALUATION_VERSION
    assert fields["robustness.seed"] == 1                         # null → optimizer.seed
    assert [w.split("/")[1] for w in fields["wearers.walking"]] == WALKING     # dataset/subject id
    assert fields["wearers_data"].startswith("sha256:")
    assert not any(k.startswith(("optimizer.", "output", "storage", "name", "description")) for k in fields)
    same = identity(_changed(optimizer__trials=999, optimizer__time_budget_s=5.0, output="elsewhere",
                             description="another text", optimizer__polish="recommended",
                             optimizer__polish_evaluations=50))
    assert same == base
    other = identity(_changed(limits__max_contraction=0.1))
    assert other["digest"] != base["digest"]
    assert first_difference(fields, other["fields"]) == ("limits.max_contraction", "0.25 → 0.1")
    seeded = identity(_changed(optimizer__seed=2))                 # the draws' seed follows optimizer.seed
    assert first_difference(fields, seeded["fields"]) == ("robustness.seed", "1 → 2")


def test_own_gait_files_count_by_their_content_not_their_paths(tmp_path):
    """The run folder's study.resolved.yaml (absolute paths) is the same problem; the same file with
    other content is not (``wearers_data``)."""
    from tests._gaitfiles import GRF, IK

    from exodesign.optimize.fronts import first_difference
    from exodesign.optimize.loop import problem_identity
    from exodesign.optimize.run_folder import write_resolved_study
    from exodesign.optimize.setup import build_problem
    from exodesign.study import load_study

    shutil.copy(IK, tmp_path / "ik.mot")
    shutil.copy(GRF, tmp_path / "grf.mot")
    d = _base()
    d["population"] = {"name": "none", "files": [{"paths": ["ik.mot"], "grf": "grf.mot", "gait": "walking",
                                                  "height_m": 1.8, "mass_kg": 72.0, "model": "gait2392"}]}
    study_file = _write(tmp_path / "own.yaml", d)

    def identity(path):
        study, folder = load_study(path)
        return problem_identity(build_problem(study, folder))

    first = identity(study_file)
    assert not any(k.endswith((".paths", ".grf")) for k in first["fields"])
    run = tmp_path / "run"
    run.mkdir()
    write_resolved_study(run, load_study(study_file)[0], study_file)
    assert identity(run / "study.resolved.yaml") == first
    lines = (tmp_path / "ik.mot").read_text().splitlines(keepends=True)
    head = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader") + 2
    row = lines[head + 40].split("\t")                          # one sample of one coordinate, nudged
    row[7] = f"{float(row[7]) + 0.5:.6f}"
    lines[head + 40] = "\t".join(row)
    (tmp_path / "ik.mot").write_text("".join(lines))
    assert first_difference(first["fields"], identity(study_file)["fields"])[0] == "wearers_data"
