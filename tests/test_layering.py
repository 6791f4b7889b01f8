"""The package's import graph: no cycles, reporting/ on top (only it renders the report), and
no stage runs the test fixtures of marstrav.testing.

Edges are every import statement of a module, imports inside functions included
(`marstrav.pipeline_deps.imports_of`): a lazy import hides a cycle from Python, not
from this test.
"""

from pathlib import Path

from marstrav.config import REPO_ROOT
from marstrav.pipeline_deps import imports_of, source_deps, stage_scripts

SRC = REPO_ROOT / "src"
# Stage packages and the library under them: none may import the report renderer.
BELOW_REPORTING = ("terrain", "sim", "odometry", "labels", "data", "models", "training", "evaluation", "io")


def _modules() -> dict[str, Path]:
    modules = {}
    for path in sorted((SRC / "marstrav").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if "conf" in parts:
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: {i for i in imports_of(path, name) if i in modules and i != name} for name, path in modules.items()}


def _cycle_from(graph: dict[str, set[str]], start: str) -> list[str] | None:
    """A path start -> ... -> start, if there is one (depth-first)."""
    stack, seen = [(start, [start])], set()
    while stack:
        node, path = stack.pop()
        for nxt in sorted(graph[node]):
            if nxt == start:
                return path + [start]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, path + [nxt]))
    return None


def test_the_import_graph_has_no_cycles():
    graph = _graph()
    cycles = [c for c in (_cycle_from(graph, name) for name in graph) if c]
    assert cycles == [], "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_no_stage_package_imports_reporting():
    offenders = {
        name: sorted(d for d in deps if d.startswith("marstrav.reporting"))
        for name, deps in _graph().items()
        if name.split(".")[1:2] and name.split(".")[1] in BELOW_REPORTING
    }
    assert {k: v for k, v in offenders.items() if v} == {}


def test_no_stage_runs_the_test_fixtures():
    for stage, script in stage_scripts(REPO_ROOT / "dvc.yaml").items():
        assert "src/marstrav/testing" not in source_deps(REPO_ROOT / script), stage


def test_the_cycle_finder_sees_a_lazy_cycle(tmp_path):
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycle_from(graph, "a") == ["a", "b", "c", "a"]
    assert _cycle_from(graph, "d") is None
    (tmp_path / "m.py").write_text("def f():\n    from marstrav.reporting import report\n")
    assert "marstrav.reporting.report" in imports_of(tmp_path / "m.py", "marstrav.m")
