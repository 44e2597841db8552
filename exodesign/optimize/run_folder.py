"""Which folders a run may write into, and which of their files are the toolkit's own.

A run folder is new, empty, or a run folder of the same study: then ``--resume`` continues it and
``--overwrite`` starts it over (removing only the files a run writes). Any other non-empty folder
is refused: a run never deletes or replaces a file it did not write. Inside ``designs/`` and
``figures/``, which are replaced as whole folders, every file a run does not write is carried
over into the new folder (:func:`is_run_design_file`, :func:`is_run_figure_file`, given to
``files.atomic_directory`` as ``ours``). :class:`RunFolder` names and reads every file of
a run folder.

Links: every file a run writes, replaces or removes is an entry of the run folder itself, never
reached through a symbolic link. A link where a run keeps its own file or folder (``designs/``,
``figures/``, ``study.journal``, ``metadata.json``, ``report.md``, … and, in a sweep folder, its
height run folders) is refused in one line naming it (:func:`refuse_links`, :func:`refuse_sweep_links`)
before anything is written or removed; only optuna's journal lock ``study.journal.lock`` is a
link by design. The run folder itself may be a link (the folder the user named).
"""
from __future__ import annotations

import os
import re
from contextlib import contextmanager
from pathlib import Path

import yaml

from ..errors import InputError
from ..files import read_json, write_text
from .storage import (RunFolderLock, StorageError, is_journal_url, is_shared_url, journal_path_of, journal_url,
                      mask_secrets, open_storage, recorded_storage_url, shown_url, stored_url)

#: Files a run writes at the top of its folder (besides ``designs/`` and ``figures/``).
RUN_FILES = ("study.journal", "study.journal.lock", "run.json", "study.resolved.yaml", "metadata.json",
             "trials.parquet", "pareto_walking.csv", "pareto_running.csv", "pareto_both.csv", "hypervolume.json",
             "design_check.csv", "polished.csv", "sizes.csv", "margins.csv", "tolerances.csv", "pneumatics.csv", "report.md",
             "report.html", "sweep_height.json")
_DESIGN = re.compile(r"^(?:(?:walking|running|both|least_infeasible|polished)_\d+|recommended)\.yaml$")
_FIGURE = re.compile(r"^(?:pareto_|recommended_|least_infeasible_|convergence)[A-Za-z0-9_.-]*\.(?:png|pdf)$")


def is_run_design_file(name: str) -> bool:
    """A file name ``designs/`` of a run holds (``both_254.yaml``, ``recommended.yaml``, …)."""
    return bool(_DESIGN.match(name))


def is_run_figure_file(name: str) -> bool:
    """A file name ``figures/`` of a run holds."""
    return bool(_FIGURE.match(name))


def _is_ours(path: Path) -> bool:
    if path.name in RUN_FILES or path.name.startswith("."):      # hidden: temporary and lock files
        return True
    if path.is_dir() and path.name in ("designs", "figures"):
        check = is_run_design_file if path.name == "designs" else is_run_figure_file
        return all(check(p.name) for p in path.iterdir())
    return False


def _first_foreign(p: Path) -> str:
    """``p``'s name, or ``designs/<file>`` for the first file of ``designs/``/``figures/`` a run does not write."""
    if p.is_dir() and p.name in ("designs", "figures"):
        check = is_run_design_file if p.name == "designs" else is_run_figure_file
        inner = next((q.name for q in sorted(p.iterdir()) if not check(q.name)), None)
        if inner is not None:
            return f"{p.name}/{inner}"
    return p.name


def run_folder_study(run_dir: Path) -> str | None:
    """The study name a run folder was written for (``run.json``, else ``study.resolved.yaml``), or
    None when it is not a run folder."""
    info = run_dir / "run.json"
    name = _json_key(info, "study_name")
    if name:
        return name
    resolved = run_dir / "study.resolved.yaml"
    if resolved.is_file():
        try:
            data = yaml.safe_load(resolved.read_text())
            if isinstance(data, dict) and data.get("name"):
                return str(data["name"])
        except (OSError, yaml.YAMLError):
            pass
    if (info.is_file() or resolved.is_file() or (run_dir / "study.journal").is_file()):
        return ""
    return None


def _json_key(path: Path, key: str) -> str | None:
    """``key`` of a JSON object file, or None (missing, unreadable or not an object)."""
    try:
        value = read_json(path, tolerant=True).get(key)
    except OSError:
        return None
    return str(value) if value else None


#: Run files that are symbolic links by design (optuna's journal lock is a link to the journal).
LINKS_BY_DESIGN = ("study.journal.lock",)


def _first_link(folder: Path, names, inner=None) -> Path | None:
    """The first entry of ``folder`` named in ``names`` (or matched by ``names(name)``) that is a
    symbolic link; ``inner``: {subfolder: check(name)} whose matching entries are looked at too."""
    try:
        entries = sorted(folder.iterdir()) if folder.is_dir() else []
    except OSError:
        return None
    for p in entries:
        if p.is_symlink() and (names(p.name) if callable(names) else p.name in names):
            return p
    for sub, check in (inner or {}).items():
        d = folder / sub
        if d.is_dir() and not d.is_symlink():
            link = next((q for q in sorted(d.iterdir()) if q.is_symlink() and check(q.name)), None)
            if link is not None:
                return link
    return None


def _link_error(link: Path, field: str | None, what: str) -> InputError:
    try:
        target = os.readlink(link)
    except OSError:
        target = "?"
    kind = "folder" if link.name in ("designs", "figures") or _HEIGHT.match(link.name) else "file"
    return InputError(str(link), None, f"is a symbolic link (to {target}) where {what} keeps its own {kind}; "
                                       "exodesign never writes or removes through a link: remove the link"
                                       + ("" if field is None else f" or choose another {field} folder"))


def refuse_links(run_dir, field: str | None = "--out") -> None:
    """Refuse (one-line :class:`~exodesign.errors.InputError` naming the link) a run folder in which a
    symbolic link stands where a run keeps its own file or folder: a name of :data:`RUN_FILES`
    (but :data:`LINKS_BY_DESIGN`), ``designs/``, ``figures/``, or a run-named file inside them."""
    run_dir = Path(run_dir)
    names = set(RUN_FILES).difference(LINKS_BY_DESIGN) | {"designs", "figures"}
    link = _first_link(run_dir, names, {"designs": is_run_design_file, "figures": is_run_figure_file})
    if link is not None:
        raise _link_error(link, field, "a run")


def _entries(folder: Path, field: str) -> list[Path]:
    """The entries of an output folder ([] if it does not exist); a file in its place is refused."""
    if not folder.exists():
        return []
    if not folder.is_dir():
        raise InputError(str(folder), field, "is a file, not a folder")
    return sorted(folder.iterdir())


def check_run_folder(run_dir, study_name: str, *, resume: bool = False, overwrite: bool = False,
                     field: str = "--out") -> None:
    """Refuse a run folder a run may not write into (see the module docstring); one-line
    :class:`~exodesign.errors.InputError` naming the folder and ``field``."""
    run_dir = Path(run_dir)
    entries = _entries(run_dir, field)
    if not entries:
        return
    refuse_links(run_dir, field)
    owner = run_folder_study(run_dir)
    if owner is None:
        foreign = next((_first_foreign(p) for p in entries if not _is_ours(p)), entries[0].name)
        raise InputError(str(run_dir), field, f"holds files that are not an exodesign run (e.g. {foreign}); "
                                              "choose a new or empty folder")
    if owner and owner != study_name:
        raise InputError(str(run_dir), field, f"holds a run of study {owner!r}, not {study_name!r}; choose another "
                                              "folder")
    if not resume and not overwrite and ((run_dir / "run.json").exists() or (run_dir / "study.journal").exists()):
        raise InputError(str(run_dir), field, "already holds a run; continue it with --resume, start it over with "
                                              "--overwrite, or choose another folder")
    if resume and overwrite:
        raise InputError(str(run_dir), field, "give --resume or --overwrite, not both")


def recorded_mode_is_deterministic(run_dir) -> bool:
    """Whether the run recorded in ``run_dir/run.json`` ran in the deterministic mode."""
    try:
        return bool(RunFolder(run_dir).run_record(tolerant=True).get("deterministic", False))
    except OSError:
        return False


def started_but_empty(run_dir, study_name: str) -> bool:
    """A run folder of ``study_name`` whose run was stopped before it stored anything: its
    resolved study is there, no run record, no (or an empty) embedded journal."""
    run_dir = Path(run_dir)
    journal = run_dir / "study.journal"
    return (run_folder_study(run_dir) == study_name and not (run_dir / "run.json").exists()
            and (not journal.exists() or journal.stat().st_size == 0))


def clear_run_folder(run_dir, field: str = "--out") -> list[str]:
    """Remove the files a run wrote (for ``--overwrite``); everything else stays. Returns what went.

    Works on the entries themselves, never through a link: a link where a run keeps its own file
    or folder is refused first (:func:`refuse_links`; nothing is removed), optuna's lock link is
    removed as a link."""
    run_dir = Path(run_dir)
    refuse_links(run_dir, field)
    gone = []
    for name in RUN_FILES:
        p = run_dir / name
        if p.is_symlink() or p.is_file():       # is_symlink: the link itself (LINKS_BY_DESIGN), not its target
            p.unlink()
            gone.append(name)
    for sub, check in (("designs", is_run_design_file), ("figures", is_run_figure_file)):
        folder = run_dir / sub
        if folder.is_dir() and not folder.is_symlink():
            for p in folder.iterdir():
                if p.is_file() and not p.is_symlink() and check(p.name):
                    p.unlink()
                    gone.append(f"{sub}/{p.name}")
            if not any(folder.iterdir()):
                folder.rmdir()
    return gone


@contextmanager
def idle_run_folder(run_dir, then: str):
    """Hold the run folder's lock (:class:`~exodesign.optimize.storage.RunFolderLock`, exclusive)
    while the caller rewrites or clears the folder. While a run (or its workers) searches in it:
    one-line :class:`~exodesign.optimize.storage.StorageError` naming the process that holds the
    lock (pid and host, from ``/proc/locks``) and ``then``, what to do instead. A folder that does
    not exist is not created (nothing to hold)."""
    import socket

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        yield
        return
    lock = RunFolderLock(run_dir)
    try:
        lock.acquire()
    except StorageError as e:
        if "is using this run folder" not in str(e):     # not busy: the folder cannot be opened (its own line)
            raise
        pids = RunFolderLock.holders(run_dir)
        who = (f"process{'es' if len(pids) > 1 else ''} {', '.join(map(str, pids))} on host {socket.gethostname()} "
               f"hold{'' if len(pids) > 1 else 's'} its lock" if pids else "another process holds its lock")
        raise StorageError(f"{run_dir}: a run is still searching in this folder ({who}); {then}") from None
    try:
        yield
    finally:
        lock.release()


#: Files a sweep writes at the top of its folder (besides its height run folders, ``designs/``
#: and ``figures/``).
SWEEP_FILES = ("sweep.json", "sweep.csv", "sweep_pareto.csv", "sweep.md", "sweep.html", "fixed_design.yaml",
               "fixed_design.csv", "sizes.csv")
_HEIGHT = re.compile(r"^h\d+(?:\.\d+)?$")


def check_sweep_folder(out, study_name: str, field: str = "--out") -> None:
    """A sweep folder is new, empty, or a sweep folder of the same study (its height folders are
    reused or resumed); anything else is refused in one line naming ``field``."""
    out = Path(out)
    entries = _entries(out, field)
    if not entries:
        return
    refuse_sweep_links(out, field)
    summary = out / "sweep.json"
    heights = [p for p in entries if p.is_dir() and _HEIGHT.match(p.name) and run_folder_study(p) is not None]
    if not summary.is_file() and not heights:
        foreign = next((p.name for p in entries if p.name not in SWEEP_FILES and not p.name.startswith(".")),
                       entries[0].name)
        raise InputError(str(out), field, f"holds files that are not an exodesign sweep (e.g. {foreign}); "
                                          "choose a new or empty folder")
    owner = _json_key(summary, "study")
    if owner and owner != study_name:
        raise InputError(str(out), field, f"holds a sweep of study {owner!r}, not {study_name!r}; choose "
                                              "another folder")


def _is_sweep_name(name: str) -> bool:
    return (name in SWEEP_FILES or name in ("designs", "figures") or bool(_HEIGHT.match(name))
            or bool(re.match(r"^sizes_\w+\.csv$", name)))


def refuse_sweep_links(out, field: str = "--out") -> None:
    """Refuse (one-line InputError naming the link) a sweep folder in which a symbolic link stands
    where a sweep keeps its own file or folder (:data:`SWEEP_FILES`, ``sizes_<rule>.csv``,
    ``designs/``, ``figures/``, a height run folder ``h<cm>``), or a height run folder holding one
    (:func:`refuse_links`)."""
    out = Path(out)
    link = _first_link(out, _is_sweep_name)
    if link is not None:
        raise _link_error(link, field, "a sweep")
    for p in sorted(out.iterdir()) if out.is_dir() else []:
        if _HEIGHT.match(p.name) and p.is_dir() and not p.is_symlink():
            refuse_links(p, field)


def resolved_study_dict(study, study_dir=None) -> dict:
    """The validated study with every default filled; a design-file ``base``, the user gait files
    (``population.files[].paths``, ``grf``, ``moments``) and assistance ``tables`` made absolute."""
    from ..presets import PRESETS

    d = study.model_dump(mode="json")
    d["storage"] = stored_url(d.get("storage"))          # never a password on disk
    base = d["design_space"]["base"]
    if base not in PRESETS and study_dir is not None and not Path(base).is_absolute():
        d["design_space"]["base"] = str((Path(study_dir) / base).resolve())
    if study_dir is None:
        return d
    absolute = lambda p: p if p is None or Path(p).is_absolute() else str((Path(study_dir) / p).resolve())  # noqa: E731
    for f in (d.get("population") or {}).get("files") or []:
        f["paths"] = [absolute(p) for p in f["paths"]]
        f["grf"] = absolute(f.get("grf"))
        if f.get("moments") is not None:
            f["moments"] = [absolute(m) for m in f["moments"]]
    a = d.get("assistance")
    if a and a.get("tables"):
        a["tables"] = {g: absolute(p) for g, p in a["tables"].items()}
    return d


def write_resolved_study(run_dir, study, study_path=None) -> str:
    """Write ``study.resolved.yaml`` (atomically): the validated study, defaults filled, a design-file
    ``base`` made absolute. Call it before a run starts so ``exodesign report`` can rebuild the
    problem even if the run is killed before :func:`write_run_folder`. Returns the file name."""
    study_dir = None if study_path is None else Path(study_path).resolve().parent
    resolved = resolved_study_dict(study, study_dir)
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    return write_text(Path(run_dir) / "study.resolved.yaml",
                       "# the study as searched: validated, every default filled, paths absolute\n"
                       + yaml.safe_dump(resolved, sort_keys=False, default_flow_style=None, width=100))


def _first(d: dict, *keys):
    for k in keys:
        v = d.get(k)
        if v is not None:
            return v
    return None


#: Journal file names a run folder without a recorded storage URL may hold.
JOURNAL_SUFFIXES = (".journal", ".log", ".jsonl")
#: The file a sweep writes into each height's run folder: the height, population mode and mass rule.
HEIGHT_MARKER = "sweep_height.json"


class RunFolder:
    """One run folder of ``exodesign optimize`` and every file in it, named and read here only.

    ``run.json`` is the runner's record (storage URL, study name, sessions), ``metadata.json`` the
    report's (the recommended design, counts, files), ``study.resolved.yaml`` the study as searched,
    ``sweep_height.json`` a sweep height's marker. Readers return ``{}`` for a missing record and
    raise a one-line ``InputError`` naming the file for a damaged one.
    """

    def __init__(self, path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    # ---- names -----------------------------------------------------------------------------------
    @property
    def resolved_study_file(self) -> Path:
        return self.path / "study.resolved.yaml"

    @property
    def metadata_file(self) -> Path:
        return self.path / "metadata.json"

    @property
    def run_file(self) -> Path:
        return self.path / "run.json"

    @property
    def designs_dir(self) -> Path:
        return self.path / "designs"

    # ---- records ---------------------------------------------------------------------------------
    def metadata(self, tolerant: bool = False) -> dict:
        """``metadata.json`` (``{}`` if missing)."""
        return read_json(self.metadata_file, tolerant=tolerant)

    def run_record(self, tolerant: bool = False) -> dict:
        """``run.json`` (``{}`` if missing)."""
        return read_json(self.run_file, tolerant=tolerant)

    def height_marker(self, tolerant: bool = False) -> dict:
        """``sweep_height.json`` of a sweep height (``{}`` for a plain run)."""
        return read_json(self.path / HEIGHT_MARKER, tolerant=tolerant)

    def record(self) -> dict:
        """``metadata.json`` overlaid by ``run.json``'s non-null values (the runner's win)."""
        return {**self.metadata(), **{k: v for k, v in self.run_record().items() if v is not None}}

    def write_resolved_study(self, study, study_path=None) -> str:
        return write_resolved_study(self.path, study, study_path)

    def load_study(self):
        """(study, study folder, study file) the run searched: ``study.resolved.yaml``, else the
        study path its records name."""
        from ..study import load_study

        meta = self.record()
        study_file = self.resolved_study_file
        if not study_file.exists():
            alt = _first(meta, "study_path", "study_file")
            if alt is None:
                raise InputError(str(study_file), None, "file not found (and no study path in metadata.json/run.json)")
            study_file = Path(alt)
        study, resolved_dir = load_study(study_file)
        return study, Path(_first(meta, "study_dir") or resolved_dir), study_file

    # ---- storage ---------------------------------------------------------------------------------
    def storage_url(self) -> str | None:
        """The storage URL the run's records name (None: the one journal file in the folder)."""
        meta = self.record()
        return recorded_storage_url(self.path, meta) or _first(meta, "storage")

    def resolved_storage_url(self, storage_url=None) -> str:
        """The run's storage as an URL of :func:`~exodesign.optimize.storage.open_storage`'s grammar
        (``journal:<absolute path>`` or an RDB URL). RDB URLs stay as they are (a relative SQLite
        path is taken relative to the folder if the file is there); ``journal:PATH``, ``file:PATH``
        or a plain path name a journal file, relative to the folder (a moved folder's journal moved
        with it); no URL: the one journal file in the folder."""
        run_dir = self.path
        if storage_url is None:
            storage_url = self.storage_url()
        if storage_url is None:
            found = sorted(p for p in run_dir.iterdir() if p.is_file() and p.suffix in JOURNAL_SUFFIXES
                           and not p.name.startswith("."))
            if len(found) != 1:
                raise InputError(str(run_dir), "storage_url",
                                 "no storage URL in metadata.json/run.json and not exactly one journal file in the folder")
            storage_url = str(found[0])
        url = str(storage_url)
        # the grammar of storage.py (is_shared_url, journal_path_of; shown_url in messages), plus
        # ``file:PATH`` and plain paths for journal files
        if is_shared_url(url) and not url.startswith("file:"):
            if url.startswith("sqlite:///") and not url.startswith("sqlite:////"):
                rel = url[len("sqlite:///"):]
                if not Path(rel).exists() and (run_dir / rel).exists():
                    url = f"sqlite:///{(run_dir / rel).resolve()}"
            return url
        path = str(journal_path_of(url)) if is_journal_url(url) else url
        if path.startswith("file:"):
            path = path[len("file:"):]
        if path.startswith("//"):
            path = path[2:]
        p = Path(path)
        if not p.is_absolute():
            p = p if p.exists() and not (run_dir / p).exists() else run_dir / p
        if not p.is_file() and (run_dir / p.name).is_file():
            p = run_dir / p.name
        if not p.is_file():
            raise InputError(shown_url(str(p)), "storage_url", "journal file not found")
        return journal_url(p.resolve())

    def open_storage(self, storage_url=None):
        """The run's optuna storage (read only: no repair, no lock), through ``storage.open_storage``."""
        url = self.resolved_storage_url(storage_url)
        return url if not is_journal_url(url) else open_storage(url).storage

    def optuna_study(self, study_name: str | None = None):
        """The run's optuna Study: the name its records give (or ``study_name``, or the only one)."""
        import optuna

        storage_url = self.storage_url()
        storage = self.open_storage(storage_url)
        try:
            names = optuna.study.get_all_study_names(storage)
        except Exception as e:  # noqa: BLE001 — unreachable server, missing password, missing driver
            why = mask_secrets((str(e).strip().splitlines() or [type(e).__name__])[0], storage_url)[:200]
            raise InputError(str(self.run_file), "storage_url",
                             f"cannot open {shown_url(str(storage_url))} ({why}); the run folder records no password: "
                             "give it in PGPASSWORD or a password file (~/.pgpass)") from None
        runner, ours = self.run_record(), self.metadata()
        for cand in (_first(runner, "optuna_study_name", "study_name"), _first(ours, "optuna_study_name"), study_name):
            if cand in names:
                return optuna.load_study(study_name=cand, storage=storage)
        if len(names) != 1:
            raise InputError(str(self.path), "optuna_study_name",
                             f"cannot tell which optuna study to report (storage has {names})")
        return optuna.load_study(study_name=names[0], storage=storage)

    # ---- the recommended design ------------------------------------------------------------------
    def recommended(self) -> dict:
        """``metadata.json``'s ``recommended`` record of a feasible design (InputError naming the
        field when the run has none)."""
        meta = self.metadata()
        rec = meta.get("recommended")
        if not meta:
            raise InputError(str(self.metadata_file), "recommended", "file not found: the run has no report yet "
                             f"(write it with `exodesign report {self.path}`)")
        if not rec:
            raise InputError(str(self.metadata_file), "recommended", "no recommended design (the run stored no trial)")
        if not rec.get("feasible"):
            raise InputError(str(self.metadata_file), "recommended",
                             "no feasible design: nothing is recommended; give a trial number (the report lists "
                             "the least-infeasible ones)")
        return rec
