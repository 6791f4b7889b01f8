"""Which source a pipeline script runs: the `src/` deps its DVC stage must list.

A stage's outputs depend on every module its script imports, directly or through other
modules, imports inside functions included. Hand-kept lists in dvc.yaml missed some: a
change under src/marstrav/io/ (how bags are read) reran neither odometry nor labels.
`source_deps` derives the list from the code, at package granularity: a subpackage
(`src/marstrav/io`) as a directory, a top-level module (`src/marstrav/config.py`) as
a file. tests/test_dvc_deps.py holds dvc.yaml to it;

    python -m marstrav.pipeline_deps

prints each stage's list; `--write` puts them into dvc.yaml in place of its `src/` deps.
"""

from __future__ import annotations

import ast
from pathlib import Path

from marstrav.config import REPO_ROOT

PACKAGE = "marstrav"


def module_file(name: str, src: Path) -> Path | None:
    """The file of module `name` under `src` (a package's __init__.py); None if not ours."""
    base = src.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


def imports_of(path: Path, module: str) -> set[str]:
    """Every module named by an import statement anywhere in `path` (module `module`),
    relative imports resolved; `from pkg import name` counts `pkg.name` too, which is a
    module when `name` is a submodule and is dropped later when it is not."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                prefix = ".".join(parts[: len(parts) - node.level + 1])
                base = f"{prefix}.{node.module}" if node.module else prefix
            else:
                base = node.module or ""
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if name == PACKAGE or name.startswith(PACKAGE + ".")}


def imported_files(script: Path, src: Path) -> set[Path]:
    """Files of the package a script runs: its imports, theirs, and the __init__.py of
    every package on the way (importing a.b.c runs a and a.b first)."""
    seen: set[str] = set()
    files: set[Path] = set()
    todo = sorted(imports_of(script, "__main__"))
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parts = name.split(".")
        todo.extend(".".join(parts[:k]) for k in range(1, len(parts)))
        path = module_file(name, src)
        if path is None:
            continue
        files.add(path)
        todo.extend(sorted(imports_of(path, name) - seen))
    return files


def source_deps(script: Path, repo: Path = REPO_ROOT) -> list[str]:
    """dvc.yaml deps for the script's source: subpackage directories and top-level files."""
    out = set()
    for path in imported_files(script, repo / "src"):
        rel = path.relative_to(repo).parts  # ("src", "marstrav", ...)
        out.add("/".join(rel[:3]) if len(rel) > 3 else "/".join(rel))
    return sorted(out)


def stage_scripts(dvc_yaml: Path) -> dict[str, str]:
    """{stage: pipeline script} of every stage in dvc.yaml (foreach stages by name)."""
    import yaml

    stages = yaml.safe_load(dvc_yaml.read_text())["stages"]
    return {name: (body.get("do", body))["cmd"].split()[1] for name, body in stages.items()}


def with_source_deps(text: str, deps: dict[str, list[str]]) -> str:
    """dvc.yaml's text with each stage's `- src/...` dep lines replaced by `deps[stage]`,
    written after the stage's `- pipelines/<script>` line at its indent; the rest kept."""
    out: list[str] = []
    stage = None
    for line in text.splitlines(keepends=True):
        stripped = line.strip()
        if line.startswith("  ") and not line.startswith("   ") and stripped.endswith(":"):
            stage = stripped[:-1]
        if stripped.startswith("- src/"):
            continue
        out.append(line)
        if stage in deps and stripped.startswith("- pipelines/"):
            indent = line[: len(line) - len(line.lstrip())]
            out.extend(f"{indent}- {dep}\n" for dep in deps[stage])
    return "".join(out)


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m marstrav.pipeline_deps",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--write", action="store_true", help="rewrite the src/ deps of dvc.yaml")
    args = parser.parse_args(argv)
    dvc_yaml = REPO_ROOT / "dvc.yaml"
    deps = {stage: source_deps(REPO_ROOT / script) for stage, script in stage_scripts(dvc_yaml).items()}
    if args.write:
        dvc_yaml.write_text(with_source_deps(dvc_yaml.read_text(), deps))
        print(f"wrote the src/ deps of {len(deps)} stages into {dvc_yaml}")
        return
    for stage, paths in deps.items():
        print(f"{stage}:")
        print("".join(f"  - {path}\n" for path in paths), end="")


if __name__ == "__main__":
    main()
