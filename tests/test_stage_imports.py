"""No stage imports another stage: what stages share lives in non-stage modules
(marstrav.layout, marstrav.io.manifest, marstrav.odometry.stored, ...)."""

from pathlib import Path

from marstrav.config import REPO_ROOT
from marstrav.pipeline_deps import imports_of

SRC = REPO_ROOT / "src"


def _module(path: Path, src: Path) -> str:
    parts = path.relative_to(src).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_stage(module: str) -> bool:
    """marstrav.<pkg>.stage, marstrav.<pkg>.<x>_stage: a DVC stage's entry module."""
    last = module.rpartition(".")[2]
    return last == "stage" or last.endswith("_stage")


def stage_import_violations(src: Path = SRC) -> list[str]:
    """'importer -> stage' for every import of a stage module by another stage module or
    by a module of another package."""
    found = []
    for path in sorted(src.rglob("*.py")):
        importer = _module(path, src)
        for name in sorted(imports_of(path, importer)):
            if not is_stage(name) or name == importer:
                continue
            same_package = importer.rpartition(".")[0] == name.rpartition(".")[0]
            if is_stage(importer) or not same_package:
                found.append(f"{importer} -> {name}")
    return found


def test_no_stage_imports_another_stage():
    assert stage_import_violations() == []


def test_the_scan_sees_lazy_imports_across_packages_and_between_stages(tmp_path):
    files = {
        "marstrav/__init__.py": "",
        "marstrav/data/__init__.py": "",
        "marstrav/data/build.py": "def f():\n    from marstrav.labels.stage import poses_for\n",
        "marstrav/labels/__init__.py": "",
        "marstrav/labels/stage.py": "",
        "marstrav/labels/quality_stage.py": "from .stage import x\n",
        "marstrav/labels/helpers.py": "from marstrav.labels import stage\n",  # same package, not a stage: fine
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert stage_import_violations(tmp_path) == [
        "marstrav.data.build -> marstrav.labels.stage",
        "marstrav.labels.quality_stage -> marstrav.labels.stage",
    ]
