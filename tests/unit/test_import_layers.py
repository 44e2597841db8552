"""The package's imports flow one way: no circle, and no module imports one on a higher floor.

Every ``import``/``from … import`` of an ``exodesign`` module counts, at the top of a file or
inside a function. The floors (lowest first) are the layer order stated in the README."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.fast

ROOT = Path(__file__).resolve().parents[2] / "exodesign"

#: Floors, lowest first: a module may import modules of its own floor or below. A name matches a
#: module and everything under it (``gait`` matches ``gait.cycles``).
FLOORS = (
    ("errors", "files", "yamlio", "numerics", "numba_cache"),
    ("data", "gait", "imu"),                                      # recordings in
    ("anthropometry",),
    ("geometry", "presets", "reference"),
    ("actuators", "air", "valves", "pressures", "assistance"),   # physical sub-models
    ("kinematics", "inverse"),
    ("sizing", "cover", "robustness", "pneumatics", "tolerance", "evaluation"),
    ("study",),
    ("engines", "optimize"),
    ("sizes",),
    ("optimize.results", "optimize.run_folder", "optimize.views"),
    ("report",),
    ("runs", "sweep"),
    ("export",),
    ("cli", "__main__"),
)


def modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = modules()


def floor(name: str) -> int:
    best, at = -1, None
    for k, names in enumerate(FLOORS):
        for n in names:
            if (name == n or name.startswith(n + ".")) and len(n) > best:
                best, at = len(n), k
    if at is None:
        raise AssertionError(f"exodesign.{name} is on no floor: add it to FLOORS (and to the README's layer order)")
    return at


def imports(name: str) -> set[str]:
    """Package modules ``name`` imports (relative names without ``exodesign.``)."""
    path = MODULES[name]
    pkg = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    if name == "":
        pkg = []
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name[len("exodesign."):] for a in node.names if a.name.startswith("exodesign.")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").startswith("exodesign"):
                mod = node.module[len("exodesign."):] if node.module != "exodesign" else ""
            else:
                continue
            subs = [f"{mod}.{a.name}" if mod else a.name for a in node.names]
            # ``from pkg import sub`` imports the module sub; ``from pkg import name`` imports pkg itself
            targets = subs + ([mod] if any(t not in MODULES for t in subs) else [])
        for t in targets:
            while t and t not in MODULES and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in MODULES and t != name and t:
                found.add(t)
    return found


GRAPH = {m: imports(m) for m in MODULES if m}


def test_every_module_is_on_a_floor():
    for m in GRAPH:
        floor(m)


def test_no_import_goes_up_a_floor():
    up = sorted(f"exodesign.{a} (floor {floor(a)}) imports exodesign.{b} (floor {floor(b)})"
                for a, deps in GRAPH.items() for b in deps if floor(b) > floor(a))
    assert not up, "\n".join(up)


def _cycles(graph: dict) -> list[list[str]]:
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    assert _cycles(GRAPH) == []


def test_the_checker_sees_circles_and_arrows_up():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert floor("report.optimize_report") > floor("optimize.results") > floor("sizes") > floor("optimize.problem")
    assert floor("gait.cycles") < floor("geometry") < floor("kinematics") < floor("optimize.runner") < floor("cli")
    assert "kinematics" in GRAPH["evaluation"] and "geometry" in GRAPH["kinematics"]


@pytest.mark.parametrize("name", ["optimize.results", "report.optimize_report", "runs"])
def test_function_level_imports_count(name):
    text = MODULES[name].read_text()
    assert "    from " in text                       # these modules import inside functions
    assert GRAPH[name]
