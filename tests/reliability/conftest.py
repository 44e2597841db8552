"""A real PostgreSQL server for the reliability suite.

``EXODESIGN_TEST_POSTGRES_URL`` (a superuser URL, e.g. ``postgresql://postgres@127.0.0.1:5432/postgres``)
names a server to use; without it a throwaway cluster is started on loopback — ``initdb`` +
``pg_ctl`` from Debian's ``postgresql`` packages (``/usr/lib/postgresql/<v>/bin``, or ``pg_ctl``
on PATH) in a temporary folder, on a free port, as the ``postgres`` user when the tests run as
root — and removed after the session. Each test gets its own database (``pg_url``).

Where no server can be started the PostgreSQL tests are skipped, saying why — except when
``CI=true``: then they FAIL (CI must run them; ``.ci/run`` installs the server packages).
"""
from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
import uuid
from pathlib import Path
from urllib.parse import urlsplit, urlunsplit

import pytest

IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def _no_server(reason: str):
    msg = f"no PostgreSQL server for the tests: {reason}"
    if IN_CI:
        pytest.fail(msg + " — CI must run the PostgreSQL tests (.ci/run installs Debian's postgresql packages)",
                    pytrace=False)
    pytest.skip(msg + "; install Debian's postgresql package or set EXODESIGN_TEST_POSTGRES_URL")


def _pg_bindir() -> Path | None:
    explicit = os.environ.get("EXODESIGN_PG_BINDIR")
    candidates = [explicit] if explicit else []
    candidates += sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=lambda p: int(Path(p).parent.name)
                         if Path(p).parent.name.isdigit() else 0, reverse=True)
    which = shutil.which("pg_ctl")
    if which:
        candidates.append(str(Path(which).resolve().parent))
    for c in candidates:
        if c and (Path(c) / "pg_ctl").exists() and (Path(c) / "initdb").exists():
            return Path(c)
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Cluster:
    """initdb + pg_ctl start in a temp folder; stop + remove."""

    def __init__(self, bindir: Path):
        self.bindir = bindir
        self.dir = Path(tempfile.mkdtemp(prefix="exodesign-pg-"))
        self.data = self.dir / "data"
        self.port = _free_port()
        self.user_kw = {}
        if os.geteuid() == 0:                     # the server refuses to run as root
            import pwd

            for name in ("postgres", "nobody"):
                try:
                    pw = pwd.getpwnam(name)
                    break
                except KeyError:
                    pw = None
            if pw is None:
                raise RuntimeError("running as root and neither a postgres nor a nobody user exists")
            os.chown(self.dir, pw.pw_uid, pw.pw_gid)
            self.user_kw = {"user": pw.pw_uid, "group": pw.pw_gid}

    def _run(self, *args, timeout=120):
        return subprocess.run([str(self.bindir / args[0]), *args[1:]], capture_output=True, text=True,
                              timeout=timeout, cwd=self.dir, **self.user_kw)

    def start(self) -> str:
        r = self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "-E", "UTF8",
                      "--locale=C", "--no-sync")
        if r.returncode:
            raise RuntimeError(f"initdb failed: {r.stderr.strip()[-500:]}")
        opts = (f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c max_connections=200 "
                "-c shared_buffers=32MB")
        r = self._run("pg_ctl", "-D", str(self.data), "-l", str(self.dir / "server.log"), "-o", opts, "-w",
                      "-t", "60", "start")
        if r.returncode:
            log = (self.dir / "server.log").read_text()[-800:] if (self.dir / "server.log").exists() else ""
            raise RuntimeError(f"pg_ctl start failed: {r.stderr.strip()[-500:]} {log}")
        return f"postgresql://postgres@127.0.0.1:{self.port}/postgres"

    def stop(self) -> None:
        try:
            self._run("pg_ctl", "-D", str(self.data), "-m", "immediate", "-w", "stop", timeout=60)
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)


def _connect(url):
    import psycopg

    parts = urlsplit(url)
    return psycopg.connect(urlunsplit(("postgresql",) + tuple(parts[1:])), autocommit=True, connect_timeout=10)


def _wait_ready(url, timeout=30.0):
    t = time.monotonic()
    while True:
        try:
            _connect(url).close()
            return
        except Exception:  # noqa: BLE001
            if time.monotonic() - t > timeout:
                raise
            time.sleep(0.2)


@pytest.fixture(scope="session")
def postgres_server():
    """A superuser URL of a running PostgreSQL server (see the module doc)."""
    try:
        import psycopg  # noqa: F401
    except ImportError:
        _no_server("the psycopg driver is not installed (pip install 'psycopg[binary]', the `postgres` extra)")
    url = os.environ.get("EXODESIGN_TEST_POSTGRES_URL")
    if url:
        try:
            _wait_ready(url, 10)
        except Exception as e:  # noqa: BLE001
            _no_server(f"EXODESIGN_TEST_POSTGRES_URL={url} does not answer ({e})")
        yield url
        return
    bindir = _pg_bindir()
    if bindir is None:
        _no_server("no initdb/pg_ctl found (/usr/lib/postgresql/*/bin or PATH)")
    cluster = _Cluster(bindir)
    try:
        url = cluster.start()
        _wait_ready(url)
    except Exception as e:  # noqa: BLE001
        cluster.stop()
        _no_server(f"the throwaway cluster did not start ({e})")
    try:
        yield url
    finally:
        cluster.stop()


@pytest.fixture
def pg_url(postgres_server):
    """A fresh, empty database on the test server (dropped afterwards): its URL."""
    name = "exo_" + uuid.uuid4().hex[:12]
    with _connect(postgres_server) as c:
        c.execute(f'CREATE DATABASE "{name}"')
    parts = urlsplit(postgres_server)
    url = urlunsplit((parts.scheme, parts.netloc, "/" + name, parts.query, parts.fragment))
    yield url
    try:
        with _connect(postgres_server) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    except Exception:  # noqa: BLE001 — best effort
        pass


@pytest.fixture(params=["journal", "postgres"])
def shared_storage(request, tmp_path):
    """('journal', None) — the embedded journal default — or ('postgres', URL of a fresh database)."""
    if request.param == "journal":
        return "journal", None
    return "postgres", request.getfixturevalue("pg_url")
