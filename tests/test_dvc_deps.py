"""dvc.yaml's source deps are what each stage's script imports (marstrav.pipeline_deps)."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

from marstrav.config import REPO_ROOT
from marstrav.pipeline_deps import source_deps, stage_scripts, with_source_deps


def _package(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / "src" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_deps_follow_imports_through_modules_and_inside_functions(tmp_path):
    repo = _package(
        tmp_path,
        {
            "marstrav/__init__.py": "",
            "marstrav/config.py": "",
            "marstrav/io/__init__.py": "",
            "marstrav/io/bags.py": "from .messages import x\n",  # relative, one level
            "marstrav/io/messages.py": "x = 1\n",
            "marstrav/odometry/__init__.py": "",
            "marstrav/odometry/kiss.py": "def f():\n    from marstrav.io.bags import x\n",  # lazy import
            "marstrav/unused/__init__.py": "",
        },
    )
    script = tmp_path / "pipelines" / "odometry.py"
    script.parent.mkdir()
    script.write_text("import numpy\nfrom marstrav import config\nfrom marstrav.odometry import kiss\n")
    assert source_deps(script, repo) == [
        "src/marstrav/__init__.py",
        "src/marstrav/config.py",
        "src/marstrav/io",
        "src/marstrav/odometry",
    ]


def test_dvc_yaml_lists_exactly_the_source_each_stage_imports():
    stages = yaml.safe_load((REPO_ROOT / "dvc.yaml").read_text())["stages"]
    for stage, script in stage_scripts(REPO_ROOT / "dvc.yaml").items():
        listed = sorted(d for d in stages[stage].get("do", stages[stage])["deps"] if d.startswith("src/"))
        assert listed == source_deps(REPO_ROOT / script), (
            f"dvc.yaml stage {stage}: src deps differ from its imports; run python -m marstrav.pipeline_deps --write"
        )


def test_rewriting_keeps_other_lines_and_replaces_src_deps():
    text = "stages:\n  odometry:\n    deps:\n      - pipelines/odometry.py\n      - src/old\n      - data/bags\n"
    assert with_source_deps(text, {"odometry": ["src/marstrav/io"]}) == (
        "stages:\n  odometry:\n    deps:\n      - pipelines/odometry.py\n      - src/marstrav/io\n      - data/bags\n"
    )


def _dvc(repo: Path, *args: str) -> str:
    dvc = Path(sys.executable).with_name("dvc")
    return subprocess.run([str(dvc), *args], cwd=repo, check=True, capture_output=True, text=True).stdout


def test_changing_a_file_under_io_reruns_odometry_and_labels(tmp_path):
    """The issue's check, with the real dvc.yaml's source deps (data deps and outs left
    out, commands replaced: only the deps are under test)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "conf")
    shutil.copytree(REPO_ROOT / "src", tmp_path / "src", ignore=ignore)
    shutil.copytree(REPO_ROOT / "pipelines", tmp_path / "pipelines", ignore=ignore)
    real = yaml.safe_load((REPO_ROOT / "dvc.yaml").read_text())["stages"]
    stages = {}
    for name in ("odometry", "labels", "report"):
        deps = [d for d in real[name]["deps"] if d.startswith(("src/", "pipelines/"))]
        stages[name] = {"cmd": "echo ok", "deps": deps}
    (tmp_path / "dvc.yaml").write_text(yaml.safe_dump({"stages": stages}))
    _dvc(tmp_path, "init", "--no-scm", "-q")
    _dvc(tmp_path, "repro", "-q")
    assert json.loads(_dvc(tmp_path, "status", "--json")) == {}
    with open(tmp_path / "src" / "marstrav" / "io" / "bag_reader.py", "a") as handle:
        handle.write("\n# a change in how bags are read\n")
    changed = json.loads(_dvc(tmp_path, "status", "--json"))
    assert sorted(changed) == ["labels", "odometry", "report"], changed
    assert all({"changed deps": {"src/marstrav/io": "modified"}} in changed[s] for s in changed), changed
