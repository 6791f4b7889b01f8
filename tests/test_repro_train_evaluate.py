"""Acceptance: deleting data/models and data/eval and running the pipeline again
reproduces the metrics exactly (slow: the smoke pipeline runs, then train + evaluate
run again).

The second run is `dvc repro --no-run-cache evaluate`: what `make repro` does after the
deletion, except that DVC may not restore the outputs from its run cache. So train and
evaluate really run again, and nothing upstream of them does."""

import json
import shutil

import pytest
import yaml

pytestmark = pytest.mark.slow


def _flatten(value, prefix=""):
    """{"a": {"b": [1, 2]}} -> {"a.b[0]": 1, "a.b[1]": 2}."""
    if isinstance(value, dict):
        items = ((f"{prefix}.{key}" if prefix else key, item) for key, item in value.items())
        return {k: v for path, item in items for k, v in _flatten(item, path).items()}
    if isinstance(value, list):
        return {k: v for i, item in enumerate(value) for k, v in _flatten(item, f"{prefix}[{i}]").items()}
    return {prefix: value}


def _json_diff(first: bytes, second: bytes) -> str:
    """The keys whose values differ between two JSON files, with both values and the difference."""
    a, b = _flatten(json.loads(first)), _flatten(json.loads(second))
    lines = []
    for key in sorted(a.keys() | b.keys()):
        if key not in b:
            lines.append(f"  {key}: {a[key]!r} -> (missing)")
        elif key not in a:
            lines.append(f"  {key}: (missing) -> {b[key]!r}")
        elif a[key] != b[key] or type(a[key]) is not type(b[key]):
            delta = ""
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a[key], b[key])):
                delta = f"  (diff {b[key] - a[key]:+.3g})"
            lines.append(f"  {key}: {a[key]!r} -> {b[key]!r}{delta}")
    if not lines:
        return "  same values, different bytes (formatting or key order)"
    return "\n".join(lines)


def test_train_and_evaluate_repeat_byte_for_byte(tmp_path, project_copy):
    root = tmp_path
    run = project_copy(root, timeout_s=3000)
    # train runs `foreach: ${variants}`: the names are the keys of params.yaml's variants
    variants = list(yaml.safe_load((root / "params.yaml").read_text())["variants"])
    metrics = root / "reports/metrics"
    files = ["ablation.json", *(f"train_{variant}.json" for variant in variants)]

    run("dvc", "repro", "evaluate")
    before = {name: (metrics / name).read_bytes() for name in files}

    shutil.rmtree(root / "data/models")
    shutil.rmtree(root / "data/eval")
    again = run("dvc", "repro", "--no-run-cache", "evaluate")
    ran = {line.split("'")[1] for line in again.splitlines() if line.startswith("Running stage '")}
    assert ran == {*(f"train@{variant}" for variant in variants), "evaluate"}, again[-4000:]

    after = {name: (metrics / name).read_bytes() for name in files}
    differ = {name: _json_diff(before[name], after[name]) for name in files if before[name] != after[name]}
    assert not differ, "not reproduced:\n" + "\n".join(f"{name}:\n{diff}" for name, diff in differ.items())
