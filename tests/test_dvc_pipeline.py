"""Acceptance: the DVC pipeline reproduces, skips when nothing changed, and a changed
terrain parameter in conf/ re-runs only what depends on it."""

import pytest


@pytest.fixture
def project(tmp_path, project_copy):
    return tmp_path, project_copy(tmp_path)


def test_repro_then_noop_then_only_the_changed_terrain(project):
    project, run = project
    # the terrain stages only: the whole pipeline runs in the slow end-to-end test
    first = run("dvc", "repro", "terrain_report")
    assert "Running stage 'terrain@plains'" in first and "Running stage 'terrain@rocky'" in first
    assert (project / "reports/terrain.json").is_file()
    assert (project / "reports/figures/terrain_rocky.png").is_file()

    again = run("dvc", "repro", "terrain_report")
    assert "Running stage" not in again

    rocky = project / "conf/terrain/rocky.yaml"
    rocky.write_text(rocky.read_text().replace("rms_slope_deg: 3.5", "rms_slope_deg: 3.8"))
    changed = run("dvc", "exp", "run", "terrain_report", "-S", "experiment=smoke")
    assert "Running stage 'terrain@rocky'" in changed
    assert "Running stage 'terrain@plains'" not in changed
    assert "rms_slope_deg: 3.8" in (project / "params.yaml").read_text()
