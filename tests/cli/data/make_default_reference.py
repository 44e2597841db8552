"""Build ``default_seed1_reference.json.gz`` from a run folder of ``studies/default.yaml``.

``python tests/cli/data/make_default_reference.py RUN_DIR``, RUN_DIR from
``OPENBLAS_CORETYPE=Haswell exodesign optimize studies/default.yaml --out RUN_DIR`` (the kernels
the test runs with). The reference holds, per trial, its
state and a SHA-256 digest of its float64 params (sorted names), values and constraints (the
run's constraint order), the whole rows of the first and last generation, the Pareto sets and
the recommended design; ``tests/cli/test_default_reference.py`` compares a fresh run with it.
"""
from __future__ import annotations

import gzip
import json
import sys
from pathlib import Path

import numpy as np
import optuna
import yaml

HERE = Path(__file__).parent
REFERENCE = HERE / "default_seed1_reference.json.gz"
N_ROWS = 100


def trial_rows(run_dir: Path) -> dict:
    """Trials of the run's journal through ``optuna.load_study``: names, per-trial vectors."""
    meta = json.loads((run_dir / "metadata.json").read_text())
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(run_dir / "study.journal")))
    study = optuna.load_study(study_name=meta["optuna_study_name"], storage=storage)
    trials = study.get_trials(deepcopy=False)
    params = sorted(trials[0].params)
    cnames = list(meta["constraints"])
    rows = []
    for t in trials:
        g = [t.constraints[c] for c in cnames]   # optuna >= 5: named constraints
        rows.append({"number": t.number, "state": t.state.name, "params": [t.params[p] for p in params],
                     "values": list(t.values or []), "constraints": g})
    return {"param_names": params, "constraint_names": cnames, "rows": rows}


def digest(row: dict) -> str:
    import hashlib
    v = np.asarray(row["params"] + row["values"] + row["constraints"], dtype=np.float64)
    return hashlib.sha256(row["state"].encode() + v.tobytes()).hexdigest()[:24]


def run_summary(run_dir: Path) -> dict:
    """Pareto sets (trial numbers per set, knee) and the recommended design file's content."""
    meta = json.loads((run_dir / "metadata.json").read_text())
    sets = {}
    for name in ("walking", "running", "both"):
        lines = (run_dir / f"pareto_{name}.csv").read_text().splitlines()
        head = lines[0].split(",")
        sets[name] = sorted(int(line.split(",")[head.index("number")]) for line in lines[1:])
    rec = yaml.safe_load((run_dir / "designs" / "recommended.yaml").read_text())
    rec.pop("description", None)
    return {"pareto_sets": sets, "knee": {k: v["knee_trial"] for k, v in meta["pareto_sets"].items()},
            "recommended_trial": meta["recommended"]["trial"], "recommended_design": rec}


def main(run_dir: str) -> None:
    run = Path(run_dir)
    t = trial_rows(run)
    rows = t.pop("rows")
    ref = {"study": "studies/default.yaml", "optuna": optuna.__version__, **t,
           "digests": [[r["number"], r["state"], digest(r)] for r in rows],
           "first_rows": rows[:N_ROWS], "last_rows": rows[-N_ROWS:], **run_summary(run)}
    with gzip.open(REFERENCE, "wt") as fh:
        json.dump(ref, fh)
    print(f"{REFERENCE}: {len(rows)} trials")


if __name__ == "__main__":
    main(sys.argv[1])
