"""numba's on-disk cache of the compiled kernels, found by every copy of the same code.

``numba.njit(cache=True)`` keeps machine code in ``__pycache__`` beside each source file, so a
fresh clone, checkout or installed copy compiles every kernel again (tens of seconds each).
:func:`njit` compiles as ``numba.njit`` does and keeps the machine code in a per-user folder
(:func:`cache_dir`), in one sub-folder per kernel and code version, named by :func:`code_key`: a
SHA-256 of what the compiled code is made of — the source text of the kernel's module and of every
module of the compiled functions it calls or inlines, the values of the module constants it reads,
its compile options, and the numba, llvmlite, numpy and Python versions and CPU target. Moving or
touching a file keeps the key; any edit to the text makes a new one (the code is compiled again,
never taken stale). numba's index in each folder still records the CPU (name and features) and the
function's bytecode of every entry, so code compiled for one CPU is never loaded on another.

The folder: ``$NUMBA_CACHE_DIR`` when set; else ``$EXODESIGN_CACHE_DIR/numba``, default
``$XDG_CACHE_HOME/exodesign/numba``, else ``~/.cache/exodesign/numba`` (the population cache's
folder, :func:`exodesign.gait.population.population_cache_dir`, plus ``numba``). Set empty
(``EXODESIGN_CACHE_DIR=``), or a folder that cannot be written, leaves numba's own behaviour
(``__pycache__``). Each kernel keeps its :data:`KEEP` most recently used versions; deleting the
folder is always safe. When numba's caching internals are not as expected, :func:`njit` is plain
``numba.njit(cache=True)``.

Processes that start together on an empty cache (the workers of one run, test processes) compile
each kernel once: a process that finds no entry takes the kernel version's lock file
(``<folder>.lock``, ``flock``) before it compiles and keeps it until the entry is saved; another
process wanting the same kernel waits for that lock (at most :data:`COMPILE_WAIT_S`, then compiles
itself) and loads the entry.
"""
from __future__ import annotations

import functools
import hashlib
import os
import time
import pickle
import shutil
import sys
import tempfile
import types
from pathlib import Path

import numpy as np

__all__ = ["njit", "cache_dir", "code_key", "kernel_array", "KEEP", "CACHE_ENV"]

#: Environment variable of exodesign's cache folder (also the processed populations').
CACHE_ENV = "EXODESIGN_CACHE_DIR"
#: Versions (code keys) of one kernel kept in the cache folder, most recently used first.
KEEP = 8
#: Longest wait [s] for another process's compilation of the same kernel before compiling it too.
COMPILE_WAIT_S = 600.0
#: Version of the key's recipe: a change of what :func:`code_key` hashes changes it.
_RECIPE = "exodesign-numba-cache/1"


def cache_dir() -> Path | None:
    """The folder of the compiled kernels, or None for numba's own ``__pycache__`` behaviour."""
    try:
        import numba
        given = getattr(numba.config, "CACHE_DIR", "")   # NUMBA_CACHE_DIR (or .numba_config.yaml), "" unset
    except (ImportError, AttributeError):
        given = ""
    if given:
        return Path(given)
    own = os.environ.get(CACHE_ENV)
    if own is not None:
        return Path(own) / "numba" if own else None
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except (RuntimeError, KeyError):     # no home folder
            return None
    return Path(base) / "exodesign" / "numba"


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, read-only array of ``dtype`` (``a`` itself, or a view of it, when it
    already is C-contiguous ``dtype``): the form every kernel input takes, so that each kernel is
    compiled for one signature, whichever layout, width or write flag its callers' arrays have."""
    out = np.ascontiguousarray(a, dtype=dtype)
    if out.flags.writeable:
        out = out.view()
        out.flags.writeable = False
    return out


# ---- the key -------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def _file_digest(path: str, mtime_ns: int, size: int) -> bytes:
    """SHA-256 of a file's bytes (re-read when its mtime or size changes)."""
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).digest()


def _source_digest(func) -> bytes:
    """SHA-256 of the text of the file that defines ``func`` (its code's file name when that is not
    a file: the bytecode alone, hashed by the caller, then stands for it)."""
    path = func.__code__.co_filename
    try:
        st = os.stat(path)
        return _file_digest(path, st.st_mtime_ns, st.st_size)
    except OSError:
        return b"no file: " + path.encode()


def _names(code: types.CodeType) -> set[str]:
    """Global names a code object and the code objects inside it read."""
    out = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            out |= _names(c)
    return out


def _canon(v) -> str:
    """A text of an option value that does not depend on set order."""
    if isinstance(v, (set, frozenset)):
        return "{" + ",".join(sorted(_canon(x) for x in v)) + "}"
    if isinstance(v, dict):
        return "{" + ",".join(f"{k!r}:{_canon(x)}" for k, x in sorted(v.items(), key=lambda kv: repr(kv[0]))) + "}"
    if isinstance(v, (list, tuple)):
        return "(" + ",".join(_canon(x) for x in v) + ")"
    return repr(v)


def _feed_value(h, name: str, v, seen: set) -> None:
    """Hash what a global ``name`` = ``v`` read by compiled code contributes to it."""
    h.update(f"\0global {name}:".encode())
    py = getattr(v, "py_func", None)
    if isinstance(py, types.FunctionType):                 # a compiled function: its code, options
        h.update(b"dispatcher" + _canon(getattr(v, "targetoptions", {})).encode())
        _feed_function(h, py, seen)
    elif isinstance(v, types.FunctionType):
        h.update(b"function")
        _feed_function(h, v, seen)
    elif isinstance(v, types.ModuleType):
        h.update(f"module {v.__name__}".encode())
    elif v is None or isinstance(v, (bool, int, float, complex, str, bytes)):
        h.update(f"{type(v).__name__} {v!r}".encode())
    elif isinstance(v, (np.ndarray, np.generic)):           # frozen into the code as constants
        a = np.asarray(v)
        h.update(f"array {a.dtype.str} {a.shape}".encode() + np.ascontiguousarray(a).tobytes())
    elif isinstance(v, (tuple, list, frozenset, set)):
        items = sorted(v, key=repr) if isinstance(v, (set, frozenset)) else v
        h.update(f"{type(v).__name__} {len(items)}".encode())
        for i, x in enumerate(items):
            _feed_value(h, f"{name}[{i}]", x, seen)
    else:                                                  # classes, builtins, numba objects: by name
        h.update(f"{type(v).__module__}.{type(v).__qualname__} "
                 f"{getattr(v, '__module__', '')}.{getattr(v, '__qualname__', '')}".encode())


def _feed_function(h, func, seen: set) -> None:
    """Hash a Python function's module text, bytecode and the globals and closure it reads."""
    if id(func) in seen:
        return
    seen.add(id(func))
    code = func.__code__
    h.update(f"\0function {func.__module__}.{func.__qualname__} ".encode() + _source_digest(func))
    h.update(hashlib.sha256(code.co_code).digest())
    g = func.__globals__
    for name in sorted(_names(code)):
        if name in g:
            _feed_value(h, name, g[name], seen)
    for i, cell in enumerate(func.__closure__ or ()):
        try:
            _feed_value(h, f"<closure {i}>", cell.cell_contents, seen)
        except ValueError:                                 # an empty cell
            h.update(b"<empty cell>")


def _target() -> str:
    """The CPU target numba compiles for: triple, CPU name and features (as numba's index)."""
    try:
        import llvmlite.binding as ll
        from numba.core import config
        from numba.core.codegen import get_host_cpu_features
        name, feats = getattr(config, "CPU_NAME", None), getattr(config, "CPU_FEATURES", None)
        name = ll.get_host_cpu_name() if name is None else name
        feats = get_host_cpu_features() if feats is None else feats
        return f"{ll.get_process_triple()} {name} {feats}"
    except Exception:  # noqa: BLE001 — numba's index still records the target
        return "target unknown"


def code_key(func, options: dict) -> str:
    """SHA-256 hex of what the machine code of ``func`` compiled with numba ``options`` is made of
    (module docstring). The same for any copy of the same files; mtimes and paths do not enter."""
    import llvmlite
    import numba
    h = hashlib.sha256(_RECIPE.encode())
    h.update(f"\0numba {numba.__version__} llvmlite {llvmlite.__version__} numpy {np.__version__} "
             f"python {sys.version} {sys.implementation.cache_tag} {getattr(sys, 'abiflags', '')}\0".encode())
    h.update(_target().encode())
    h.update(b"\0options " + _canon(options).encode())
    _feed_function(h, func, set())
    return h.hexdigest()


# ---- numba's cache with this key and folder --------------------------------------------------
def _touch_or_prune(folder: Path, existed: bool) -> None:
    """Mark ``folder`` used; when it is new, remove all but the :data:`KEEP` most recently used
    versions of its kernel (best effort)."""
    try:
        if existed:
            os.utime(folder)
            return
        prefix = folder.name.rsplit("-", 1)[0] + "-"
        others = [p for p in folder.parent.iterdir()
                  if p.is_dir() and p != folder and p.name.rsplit("-", 1)[0] + "-" == prefix]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for p in others[KEEP - 1:]:
            shutil.rmtree(p, ignore_errors=True)
            Path(f"{p}.lock").unlink(missing_ok=True)
    except OSError:
        pass


def _compile_lock(path: Path, wait_s: float | None = None) -> int | None:
    """An exclusive ``flock`` on ``path`` (made if missing), waited for at most ``wait_s`` [s]
    (default :data:`COMPILE_WAIT_S`); its file descriptor, or None (no lock: not possible here, or
    the wait ran out)."""
    try:
        import fcntl
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except (ImportError, OSError):
        return None
    end = time.monotonic() + (COMPILE_WAIT_S if wait_s is None else wait_s)
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return fd
        except BlockingIOError:
            if time.monotonic() >= end:
                break
            time.sleep(0.05)
        except OSError:
            break
    os.close(fd)
    return None


def _release(fd: int | None) -> None:
    if fd is not None:
        try:
            os.close(fd)              # closing the descriptor drops its flock
        except OSError:
            pass


def _make_cache_class(caching, root: Path, key: str):
    """A numba FunctionCache class whose first locator puts ``key``'s entries under ``root``."""

    class ContentLocator(caching._CacheLocator):
        """Entries of one kernel version in ``root/<module>.<function>-<key[:16]>``."""

        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._folder = root / f"{py_func.__module__}.{py_func.__qualname__}-{key[:16]}"

        def get_cache_path(self):
            return str(self._folder)

        def get_source_stamp(self):
            return key

        def get_disambiguator(self):
            return str(self._lineno)

        def ensure_cache_path(self):
            existed = self._folder.is_dir()
            super().ensure_cache_path()
            if not existed:
                _touch_or_prune(self._folder, False)

        @classmethod
        def from_function(cls, py_func, py_file):
            self = cls(py_func, py_file)
            try:                   # the version's folder is made when it first saves an entry
                root.mkdir(parents=True, exist_ok=True)
                tempfile.TemporaryFile(dir=root).close()
            except OSError:        # not writable: the next locator (numba's own)
                return None
            if self._folder.is_dir():
                _touch_or_prune(self._folder, True)
            return self

    class Impl(caching.CompileResultCacheImpl):
        _locator_classes = [ContentLocator, *caching.CompileResultCacheImpl._locator_classes]

    class ContentCache(caching.FunctionCache):
        """numba's function cache; an entry it cannot read or write is compiled instead; a miss
        compiles under the version's lock file, so that one process compiles it and the others load it."""
        _impl_class = Impl

        def _load(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except (OSError, EOFError, ValueError, pickle.UnpicklingError):
                return None

        def load_overload(self, sig, target_context):
            data = self._load(sig, target_context)
            if data is not None or not isinstance(self._impl.locator, ContentLocator):
                return data
            held = self.__dict__.setdefault("_compiling", {})
            if str(sig) not in held:
                lock = _compile_lock(Path(self._impl.locator.get_cache_path() + ".lock"))
                data = self._load(sig, target_context)         # saved while this process waited
                if data is not None:
                    _release(lock)
                    return data
                held[str(sig)] = lock                          # released once the entry is saved
            return None

        def save_overload(self, sig, data):
            try:
                super().save_overload(sig, data)
            except OSError:
                pass
            finally:
                _release(self.__dict__.get("_compiling", {}).pop(str(sig), None))

    return ContentCache


def njit(**options):
    """``numba.njit(**options, cache=True)`` whose cache is keyed by :func:`code_key` in
    :func:`cache_dir` (plain ``cache=True`` where that cannot be set up); the function itself
    when numba is not installed."""
    def decorate(func):
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            return func
        disp = numba.njit(cache=True, **options)(func)
        root = cache_dir()
        if root is None or not hasattr(disp, "_cache") or not hasattr(disp, "py_func"):
            return disp
        try:
            from numba.core import caching
            cls = _make_cache_class(caching, root, code_key(disp.py_func, options))
            setattr(disp, "_cache", cls(disp.py_func))     # the attribute Dispatcher.enable_caching sets
        except Exception:  # noqa: BLE001 — other numba internals: numba's own cache stays
            pass
        return disp
    return decorate
