"""The compiled kernels' cache (exodesign.numba_cache): keyed on the code's text, not on mtimes or
paths; in the per-user folder (or numba's own ``__pycache__`` where that cannot be written); and
found by a second copy of the same code in another folder."""
from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

numba = pytest.importorskip("numba")

pytestmark = pytest.mark.fast

from exodesign import numba_cache  # noqa: E402
from exodesign.numba_cache import cache_dir, code_key, kernel_array, njit  # noqa: E402

DEP = textwrap.dedent("""
    from exodesign.numba_cache import njit

    @njit(nogil=True, inline="always")
    def helper(x):
        return 2.0 * x
""")

KERNEL = textwrap.dedent("""
    from exodesign.numba_cache import njit
    from kdep import helper

    SCALE = 3.0

    @njit(nogil=True)
    def kernel(x):
        return helper(x) * SCALE + 1.0
""")


def _load(monkeypatch, name: str, path: Path):
    """The module ``name`` executed from ``path`` (registered in sys.modules for this test only)."""
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, name, mod)
    spec.loader.exec_module(mod)
    return mod


def _write(folder: Path, dep: str = DEP, kernel: str = KERNEL) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "kdep.py").write_text(dep)
    (folder / "kmod.py").write_text(kernel)
    return folder


def _key(monkeypatch, folder: Path) -> str:
    _load(monkeypatch, "kdep", folder / "kdep.py")
    k = _load(monkeypatch, "kmod", folder / "kmod.py").kernel
    return code_key(k.py_func, {"nogil": True})


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """The cache folder rules with exodesign's variable only (no NUMBA_CACHE_DIR)."""
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache" / "numba"


def test_the_key_follows_the_code_text_not_mtimes_or_paths(tmp_path, monkeypatch, own_cache):
    a = _write(tmp_path / "a")
    key = _key(monkeypatch, a)
    for f in ("kdep.py", "kmod.py"):                          # touched: the same key
        os.utime(a / f, (1e9, 1e9))
    assert _key(monkeypatch, a) == key
    assert _key(monkeypatch, _write(tmp_path / "b")) == key   # another folder, the same text
    edited = {
        "a comment in the kernel's file": (DEP, KERNEL + "# edited\n"),
        "the file of a function it inlines": (DEP.replace("2.0 * x", "2.0 * x + 0.0"), KERNEL),
        "a module constant it reads": (DEP, KERNEL.replace("SCALE = 3.0", "SCALE = 3.5")),
        "its dependency's compile options": (DEP.replace('inline="always"', 'inline="never"'), KERNEL),
    }
    keys = {what: _key(monkeypatch, _write(tmp_path / f"e{i}", *texts)) for i, (what, texts) in enumerate(edited.items())}
    assert all(k != key for k in keys.values()), keys
    assert len(set(keys.values())) == len(keys)
    f = _load(monkeypatch, "kmod", a / "kmod.py").kernel.py_func
    assert code_key(f, {"fastmath": {"nnan", "nsz"}}) == code_key(f, {"fastmath": {"nsz", "nnan"}})
    assert code_key(f, {"fastmath": {"nsz"}}) != code_key(f, {"fastmath": {"nnan", "nsz"}})


def test_the_folder_rules(tmp_path, monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "mine" / "numba"
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", "")              # set empty: numba's own behaviour
    assert cache_dir() is None
    monkeypatch.delenv("EXODESIGN_CACHE_DIR")
    assert cache_dir() == tmp_path / "xdg" / "exodesign" / "numba"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "exodesign" / "numba"
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "numba_dir"))   # NUMBA_CACHE_DIR wins
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "numba_dir"


def test_a_kernel_caches_in_its_versions_folder_or_else_in_numbas_own(tmp_path, monkeypatch, own_cache):
    a = _write(tmp_path / "a")
    _load(monkeypatch, "kdep", a / "kdep.py")
    k = _load(monkeypatch, "kmod", a / "kmod.py").kernel
    key = code_key(k.py_func, {"nogil": True})
    assert Path(k.stats.cache_path) == own_cache / f"kmod.kernel-{key[:16]}"
    assert k._cache._impl.locator.get_source_stamp() == key
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", str(blocker / "cache"))       # cannot be made
    k = _load(monkeypatch, "kmod", a / "kmod.py").kernel
    assert Path(k.stats.cache_path) == a / "__pycache__"                     # numba's in-tree cache
    monkeypatch.setenv("EXODESIGN_CACHE_DIR", "")
    k = _load(monkeypatch, "kmod", a / "kmod.py").kernel
    assert Path(k.stats.cache_path) == a / "__pycache__"


def test_without_the_expected_numba_internals_numbas_own_cache_stays(tmp_path, monkeypatch, own_cache):
    from numba.core import caching
    a = _write(tmp_path / "a")
    monkeypatch.delattr(caching, "_CacheLocator")
    _load(monkeypatch, "kdep", a / "kdep.py")
    k = _load(monkeypatch, "kmod", a / "kmod.py").kernel
    assert Path(k.stats.cache_path) == a / "__pycache__" and not own_cache.exists()


def test_only_the_most_recently_used_versions_are_kept(tmp_path):
    root = tmp_path / "numba"
    for i in range(numba_cache.KEEP + 3):
        p = root / f"m.f-{i:016x}"
        p.mkdir(parents=True)
        os.utime(p, (1e9 + i, 1e9 + i))
    (root / "m.other-0000000000000000").mkdir()                 # another kernel: untouched
    new = root / "m.f-ffffffffffffffff"
    new.mkdir()
    numba_cache._touch_or_prune(new, existed=False)
    left = sorted(p.name for p in root.iterdir())
    assert left == sorted([new.name, "m.other-0000000000000000"]
                          + [f"m.f-{i:016x}" for i in range(4, numba_cache.KEEP + 3)])
    assert len([n for n in left if n.startswith("m.f-")]) == numba_cache.KEEP


def test_kernel_inputs_take_one_form():
    a = np.arange(12.0).reshape(3, 4)
    for given in (a, a.T.copy().T, np.broadcast_to(a[0], (3, 4)), a.astype(np.float32), a.tolist()):
        got = kernel_array(given)
        assert got.dtype == np.float64 and got.flags.c_contiguous and not got.flags.writeable
        np.testing.assert_array_equal(got, np.asarray(given, np.float64))
    assert np.shares_memory(kernel_array(a), a) and a.flags.writeable    # a read-only view, no copy
    assert kernel_array(np.arange(3, dtype=np.int32), np.int64).dtype == np.int64


RUN = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import numpy as np
    import kmod
    y = kmod.kernel(np.float64(2.0))
    st = kmod.kernel.stats
    print(json.dumps({"y": float(y), "path": st.cache_path, "hits": sum(st.cache_hits.values()),
                      "misses": sum(st.cache_misses.values())}))
""")


def _run(folder: Path, cache: Path, **env) -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    e.update(EXODESIGN_CACHE_DIR=str(cache), PYTHONPATH=str(Path(numba_cache.__file__).parents[1]), **env)
    r = subprocess.run([sys.executable, "-c", RUN, str(folder)], env=e, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow            # four fresh interpreters (numba's import and a compile in each)
def test_two_copies_of_the_code_share_one_cache_entry(tmp_path):
    cache = tmp_path / "cache"
    first = _run(_write(tmp_path / "one"), cache)
    second = _run(_write(tmp_path / "two"), cache)
    assert (first["misses"], first["hits"]) == (1, 0)
    assert (second["misses"], second["hits"]) == (0, 1)         # loaded, not compiled
    assert first["path"] == second["path"] and first["y"] == second["y"] == 13.0
    assert sorted(p.name for p in (cache / "numba").iterdir()) == [Path(first["path"]).name,
                                                                   Path(first["path"]).name + ".lock"]
    assert sorted(p.suffix for p in Path(first["path"]).iterdir()) == [".nbc", ".nbi"]
    assert not list((tmp_path / "two").rglob("*.nb[ic]"))          # nothing beside the second copy
    # an edited line is compiled again, into its own folder
    edited = _run(_write(tmp_path / "three", kernel=KERNEL.replace("+ 1.0", "+ 2.0")), cache)
    assert (edited["misses"], edited["hits"], edited["y"]) == (1, 0, 14.0) and edited["path"] != first["path"]
    # another CPU target: compiled for it, not handed the host's code
    other = _run(tmp_path / "two", cache, NUMBA_CPU_NAME="generic")
    assert (other["misses"], other["hits"], other["y"]) == (1, 0, 13.0) and other["path"] != first["path"]


BARRIER = textwrap.dedent("""
    import json, os, sys, time
    sys.path.insert(0, sys.argv[1])
    import numpy as np
    import kmod
    gate, n = sys.argv[2], int(sys.argv[3])
    open(os.path.join(gate, str(os.getpid())), "w").close()
    while len(os.listdir(gate)) < n:          # every process imported: they ask for the kernel together
        time.sleep(0.005)
    y = kmod.kernel(np.float64(2.0))
    st = kmod.kernel.stats
    print(json.dumps({"y": float(y), "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values())}))
""")


@pytest.mark.slow            # four fresh interpreters
def test_processes_starting_together_compile_a_kernel_once(tmp_path):
    """Four processes ask for the same uncompiled kernel at the same moment: one compiles it, the
    other three wait for its lock and load what it saved."""
    folder, cache, gate = _write(tmp_path / "code"), tmp_path / "cache", tmp_path / "gate"
    gate.mkdir()
    e = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    e.update(EXODESIGN_CACHE_DIR=str(cache), PYTHONPATH=str(Path(numba_cache.__file__).parents[1]))
    procs = [subprocess.Popen([sys.executable, "-c", BARRIER, str(folder), str(gate), "4"], env=e,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(4)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        outs.append(json.loads(out.strip().splitlines()[-1]))
    assert [o["y"] for o in outs] == [13.0] * 4
    assert sorted((o["misses"], o["hits"]) for o in outs) == [(0, 1), (0, 1), (0, 1), (1, 0)], outs


def test_the_compile_lock_is_exclusive_and_its_wait_bounded(tmp_path):
    path = tmp_path / "k.lock"
    held = numba_cache._compile_lock(path)
    assert held is not None
    import time
    t = time.monotonic()
    assert numba_cache._compile_lock(path, wait_s=0.3) is None          # another holder: given up after the wait
    assert 0.3 <= time.monotonic() - t < 5.0
    numba_cache._release(held)
    again = numba_cache._compile_lock(path, wait_s=0.3)
    assert again is not None
    numba_cache._release(again)
    assert numba_cache._compile_lock(tmp_path / "missing" / "k.lock") is None   # cannot be made: no lock
