"""Secrets of a storage URL in any form: masked in every message, never written down.

Unit tests of the one masking function (:func:`exodesign.optimize.storage.mask_storage_url`) on
every password-bearing form, and the real CLI's one-line errors on a server that does not answer
(no PostgreSQL needed: ``127.0.0.1:1`` refuses at once). The run-folder and database side, with a
real server: ``tests/reliability/test_no_password.py``.
"""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from exodesign.errors import InputError
from exodesign.optimize.run_folder import RunFolder
from exodesign.optimize.storage import (SECRET_MASK, StorageError, check_storage, mask_secrets, mask_storage_url,
                                        open_storage, same_storage, shown_url, stored_url)

from .helpers import assert_one_line_error, run_cli

pytestmark = pytest.mark.fast

SECRET = "Zq7-not-for-your-eyes"
BASE = "postgresql+psycopg://ana@db.lab.example:5433/exo"

#: form → (URL with the secret, what is shown, what is stored)
FORMS = {
    "userinfo": (f"postgresql+psycopg://ana:{SECRET}@db.lab.example:5433/exo?sslmode=require",
                 "postgresql+psycopg://ana:***@db.lab.example:5433/exo?sslmode=require",
                 "postgresql+psycopg://ana@db.lab.example:5433/exo?sslmode=require"),
    "query": (f"{BASE}?password={SECRET}", f"{BASE}?password=***", BASE),
    "query_after_others": (f"{BASE}?sslmode=require&application_name=exo&password={SECRET}",
                           f"{BASE}?sslmode=require&application_name=exo&password=***",
                           f"{BASE}?sslmode=require&application_name=exo"),
    "upper_case": (f"{BASE}?PASSWORD={SECRET}&sslmode=require", f"{BASE}?PASSWORD=***&sslmode=require",
                   f"{BASE}?sslmode=require"),
    "passfile": (f"{BASE}?passfile=/home/ana/.{SECRET}.pgpass", f"{BASE}?passfile=***", BASE),
    "sslpassword": (f"{BASE}?sslmode=verify-full&sslpassword={SECRET}", f"{BASE}?sslmode=verify-full&sslpassword=***",
                    f"{BASE}?sslmode=verify-full"),
    "oauth_client_secret": (f"{BASE}?oauth_client_id=exo&oauth_client_secret={SECRET}",
                            f"{BASE}?oauth_client_id=exo&oauth_client_secret=***", f"{BASE}?oauth_client_id=exo"),
    "percent_encoded_key": (f"{BASE}?pass%77ord={SECRET}", f"{BASE}?pass%77ord=***", BASE),
    "semicolon": (f"{BASE}?sslmode=require;password={SECRET}", f"{BASE}?sslmode=require;password=***",
                  f"{BASE}?sslmode=require"),
    "unencoded_at": (f"postgresql://ana:{SECRET}@x@db/exo", "postgresql://ana:***@db/exo", "postgresql://ana@db/exo"),
    "userinfo_and_query": (f"postgresql://ana:{SECRET}@db/exo?password={SECRET}&sslmode=require",
                           "postgresql://ana:***@db/exo?password=***&sslmode=require",
                           "postgresql://ana@db/exo?sslmode=require"),
    "mysql_passwd": (f"mysql+pymysql://ana@db/exo?passwd={SECRET}", "mysql+pymysql://ana@db/exo?passwd=***",
                     "mysql+pymysql://ana@db/exo"),
}


@pytest.mark.parametrize("form", sorted(FORMS))
def test_every_secret_form_is_masked_when_shown_and_gone_when_stored(form):
    url, shown, stored = FORMS[form]
    assert mask_storage_url(url) == shown == shown_url(url)
    assert mask_storage_url(url, drop=True) == stored == stored_url(url)
    assert SECRET not in shown and SECRET not in stored
    assert same_storage(url, stored)                  # what is stored names the same storage


def test_the_stored_form_reconnects_with_libpqs_own_password_sources():
    """Nothing else of the URL changes: host, port, database, user and the other parameters stay as
    written, so ``PGPASSWORD`` or ``~/.pgpass`` (read by libpq) supply the password."""
    from sqlalchemy.engine import make_url

    for url, _, stored in FORMS.values():
        a, b = make_url(url), make_url(stored)
        if "@x@" not in url:
            assert (a.username, a.host, a.port, a.database) == (b.username, b.host, b.port, b.database)
        assert b.password is None
        assert not {k.lower() for k in b.query} & {"password", "passfile", "sslpassword", "oauth_client_secret"}
    assert same_storage(f"postgresql://ana:{SECRET}@db/exo", f"postgresql://ana@db/exo?password={SECRET}")
    assert not same_storage("postgresql://ana@db/exo", "postgresql://ana@db/other")


def test_what_has_no_secret_is_left_as_it_is():
    for url in ("journal:/runs/x/study.journal", "journal:/odd/password=1/study.journal", "sqlite:///runs/x.db",
                "postgresql://ana@db:5432/exo?sslmode=require&application_name=password", BASE):
        assert mask_storage_url(url) == url and mask_storage_url(url, drop=True) == url
    assert mask_storage_url(None) is None and stored_url(None) is None


def test_a_keyword_value_connection_string_is_masked_too():
    conninfo = f"host=db dbname=exo password='{SECRET} x' sslpassword={SECRET}"
    assert SECRET not in shown_url(conninfo) and shown_url(conninfo).count(SECRET_MASK) == 2
    assert SECRET not in stored_url(conninfo) and "host=db dbname=exo" in stored_url(conninfo)


def test_a_drivers_message_loses_the_secrets_and_pgpassword(monkeypatch):
    monkeypatch.setenv("PGPASSWORD", "env-" + SECRET)
    url = f"postgresql://ana:{SECRET.replace('-', '%2D')}@db/exo?sslpassword=k3y-{SECRET}"
    text = mask_secrets(f"failed: {SECRET} / k3y-{SECRET} / env-{SECRET}", url)
    assert SECRET not in text and text.count(SECRET_MASK) == 3


@pytest.mark.parametrize("form", ["userinfo", "query", "upper_case", "passfile", "sslpassword"])
def test_a_storage_that_does_not_open_is_one_line_without_the_secret(form):
    url = FORMS[form][0].replace("postgresql+psycopg://", "postgresql://").replace("db.lab.example:5433", "127.0.0.1:1")
    for call in (lambda: open_storage(url), lambda: check_storage(url)):
        with pytest.raises(StorageError) as e:
            call()
        msg = str(e.value)
        assert "cannot open" in msg and SECRET not in msg and "\n" not in msg, msg


def test_the_run_folders_own_url_grammar_masks_what_it_names(tmp_path):
    """``RunFolder.resolved_storage_url`` (journal:/file:/plain paths besides RDB URLs) goes through
    storage.py's grammar: a string that is no URL is a journal path, and its error masks secrets."""
    folder = RunFolder(tmp_path)
    with pytest.raises(InputError) as e:
        folder.resolved_storage_url(f"host=db password={SECRET}")
    assert SECRET not in str(e.value) and "journal file not found" in str(e.value)
    url = f"postgresql://ana:{SECRET}@db/exo?sslmode=require"
    assert folder.resolved_storage_url(url) == url            # used to connect: as given
    (tmp_path / "study.journal").write_bytes(b"")
    assert folder.resolved_storage_url("journal:study.journal") == f"journal:{(tmp_path / 'study.journal').resolve()}"
    assert folder.resolved_storage_url("file://study.journal").endswith("/study.journal")


# ---- the real CLI ---------------------------------------------------------------------------------
TINY = {
    "format": "exodesign-study/1",
    "name": "secrets",
    "population": {"subjects": ["wbds-walk-s01", "fukuchi-run-g01s01"]},
    "design_space": {"variables": [{"muscles": "all", "points": ["origin", "insertion"],
                                    "coordinates": ["along", "offset"], "delta_m": [-0.03, 0.03]}]},
    "objectives": ["walking_velocity", "running_velocity", "volume"],
    "optimizer": {"population_size": 8, "trials": 8, "seed": 3, "polish": "none"},
}


def _refused(form: str) -> str:
    return FORMS[form][0].replace("postgresql+psycopg://", "postgresql://").replace("db.lab.example:5433",
                                                                                       "127.0.0.1:1")


def _nothing_written(tmp_path: Path, *skip: Path) -> list[str]:
    return [str(p) for p in tmp_path.rglob("*") if p.is_file() and p not in skip
            and (SECRET.encode() in p.read_bytes() or b"env-" + SECRET.encode() in p.read_bytes())]


@pytest.mark.parametrize("form", ["userinfo", "query_after_others", "upper_case", "passfile", "sslpassword"])
def test_optimize_on_a_server_that_does_not_answer_is_one_line_without_the_secret(tmp_path, form):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(TINY))
    url = _refused(form)
    r = run_cli("optimize", study, "--out", tmp_path / "run", "--storage", url, "--quiet", "--no-figures",
                cwd=tmp_path, env={"PGPASSWORD": "env-" + SECRET})
    line = assert_one_line_error(r, "cannot open", "127.0.0.1:1")
    assert SECRET not in r.stdout + r.stderr, line
    assert not (tmp_path / "run").exists()                  # the folder it made for the run went again
    assert _nothing_written(tmp_path, study) == []


def test_validate_masks_the_secret_of_the_study_files_storage(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump({**TINY, "storage": _refused("query"), "output": "run"}))
    r = run_cli("validate", study, cwd=tmp_path, env={"PGPASSWORD": "env-" + SECRET})
    assert_one_line_error(r, "s.yaml", "storage", "cannot open", "password=***")
    assert SECRET not in r.stdout + r.stderr
    assert _nothing_written(tmp_path, study) == [] and not (tmp_path / "run").exists()


def test_a_connection_string_given_as_storage_is_refused_masked(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(TINY))
    r = run_cli("optimize", study, "--out", tmp_path / "run", "--storage", f"host=db password={SECRET}", "--quiet",
                cwd=tmp_path)
    assert_one_line_error(r, "expected an optuna storage URL", "password=***")
    assert SECRET not in r.stdout + r.stderr and _nothing_written(tmp_path, study) == []
