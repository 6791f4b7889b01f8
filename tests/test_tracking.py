import os
import subprocess
import sys

import mlflow
from omegaconf import OmegaConf

from marstrav.tracking import artifact_location, flatten, git_commit, repro_id, stage_run, stage_run_name, tracking_uri


def test_flatten_gives_dotted_string_params():
    assert flatten(OmegaConf.create({"a": {"b": 1, "c": [1, 2]}, "d": "x"})) == {"a.b": "1", "a.c": "[1, 2]", "d": "x"}


def test_stage_run_is_tagged_with_commit_and_stage(tmp_path):
    cfg = OmegaConf.create(
        {
            "experiment_name": "smoke",
            "tracking": {
                "uri": f"sqlite:///{tmp_path}/mlflow.db",
                "artifact_root": str(tmp_path / "art"),
                "experiment": "test",
            },
        }
    )
    with stage_run(cfg, "terrain", params={"terrain": {"k": 0.07}}) as run:
        mlflow.log_metric("rms_slope_deg", 2.5)
    client = mlflow.tracking.MlflowClient(cfg.tracking.uri)
    stored = client.get_run(run.info.run_id)
    assert stored.data.tags["marstrav.stage"] == "terrain"
    assert stored.data.tags["git_commit"] == git_commit()[0]
    assert stored.data.params == {"terrain.k": "0.07"}
    assert stored.data.metrics == {"rms_slope_deg": 2.5}
    assert stored.info.artifact_uri.startswith((tmp_path / "art").as_uri())


def _git_repo(root):
    """A committed repository with a source file and a DVC-written report."""
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@t"}
    (root / "src").mkdir()
    (root / "reports").mkdir()
    (root / "src" / "stage.py").write_text("x = 1\n")
    (root / "reports" / "summary.json").write_text("{}\n")
    for args in (["init", "-q"], ["add", "-A"], ["commit", "-qm", "init"]):
        subprocess.run(["git", *args], cwd=root, check=True, capture_output=True, env={**os.environ, **env})
    return root


def test_git_dirty_counts_source_paths_only(tmp_path):
    repo = _git_repo(tmp_path)
    sha, dirty = git_commit(repo)
    assert len(sha) == 40 and not dirty
    (repo / "reports" / "summary.json").write_text('{"mae": 0.1}\n')  # what dvc repro rewrites
    (repo / "reports" / "new.json").write_text("{}\n")
    assert git_commit(repo) == (sha, False)
    (repo / "src" / "stage.py").write_text("x = 2\n")
    assert git_commit(repo) == (sha, True)
    (repo / "src" / "stage.py").write_text("x = 1\n")
    (repo / "conf").mkdir()
    (repo / "conf" / "extra.yaml").write_text("a: 1\n")  # untracked under a source path
    assert git_commit(repo) == (sha, True)


def test_repro_id_follows_the_source_state_and_the_environment(tmp_path, monkeypatch):
    repo = _git_repo(tmp_path)
    monkeypatch.delenv("DVC_EXP_NAME", raising=False)
    first = repro_id(repo)
    assert len(first) == 12 and repro_id(repo) == first  # every stage of one invocation: the same id
    (repo / "reports" / "summary.json").write_text('{"mae": 0.1}\n')
    assert repro_id(repo) == first
    (repo / "src" / "stage.py").write_text("x = 2\n")
    changed = repro_id(repo)
    assert changed != first
    monkeypatch.setenv("DVC_EXP_NAME", "exp-1")
    assert repro_id(repo) not in (first, changed)
    monkeypatch.setenv("MARSTRAV_REPRO_ID", "nightly-42")
    assert repro_id(repo) == "nightly-42"


def _config(tmp_path, **extra):
    return OmegaConf.create(
        {
            "experiment_name": "smoke",
            **extra,
            "tracking": {
                "uri": f"sqlite:///{tmp_path}/config.db",
                "artifact_root": str(tmp_path / "art"),
                "experiment": "test",
            },
        }
    )


def test_mlflow_tracking_uri_wins_over_the_config(tmp_path):
    """In a stage's own process, as DVC starts it: the variable set, the config naming another store."""
    script = (
        "import sys; from omegaconf import OmegaConf; from marstrav.tracking import stage_run, tracking_uri\n"
        "cfg = OmegaConf.create({'tracking': {'uri': sys.argv[1], 'artifact_root': sys.argv[2], "
        "'experiment': 'test'}})\n"
        "with stage_run(cfg, 'labels') as run: print(tracking_uri(cfg), run.info.run_id)\n"
    )
    config_uri, env_uri = f"sqlite:///{tmp_path}/config.db", f"sqlite:///{tmp_path}/env.db"
    result = subprocess.run(
        [sys.executable, "-c", script, config_uri, str(tmp_path / "art")],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "MLFLOW_TRACKING_URI": env_uri},
    )
    uri, run_id = result.stdout.split()[-2:]
    assert uri == env_uri and not (tmp_path / "config.db").exists()
    assert mlflow.MlflowClient(env_uri).get_run(run_id).info.status == "FINISHED"
    assert tracking_uri(_config(tmp_path)) == config_uri  # this process started without the variable


def test_a_tracking_server_keeps_its_own_artifacts(tmp_path):
    cfg = _config(tmp_path)
    assert artifact_location(cfg) == (tmp_path / "art").as_uri()
    cfg.tracking.uri = "http://mlflow.example:5000"
    assert artifact_location(cfg) is None


def test_per_item_runs_are_named_stage_at_item_and_share_the_repro_id(tmp_path, monkeypatch):
    monkeypatch.setenv("MARSTRAV_REPRO_ID", "r1")
    names = {}
    for item in ("plains", "rocky", None):
        with stage_run(_config(tmp_path, only=item), "terrain") as run:
            names[item] = run.info.run_id
    client = mlflow.MlflowClient(f"sqlite:///{tmp_path}/config.db")
    runs = {item: client.get_run(run_id) for item, run_id in names.items()}
    assert [runs[i].info.run_name for i in ("plains", "rocky", None)] == ["terrain@plains", "terrain@rocky", "terrain"]
    assert {r.data.tags["marstrav.repro_id"] for r in runs.values()} == {"r1"}
    assert stage_run_name(_config(tmp_path), "train", "no_color") == "train@no_color"


def test_ui_url_opens_the_runs_table_of_the_experiment(tmp_path, capsys):
    from marstrav.tracking import main, runs_url

    assert (
        runs_url("http://127.0.0.1:5000/", "7")
        == "http://127.0.0.1:5000/#/experiments/7/runs?workflowType=machine_learning"
    )
    uri = f"sqlite:///{tmp_path}/mlflow.db"
    main(["ui-url", "--tracking-uri", uri, "--experiment", "marstrav"])  # no store yet: none is created
    assert "no experiment 'marstrav'" in capsys.readouterr().out
    assert not (tmp_path / "mlflow.db").exists()
    experiment_id = mlflow.MlflowClient(tracking_uri=uri).create_experiment("marstrav")
    main(["ui-url", "--tracking-uri", uri, "--experiment", "marstrav", "--server-url", "http://host:5000"])
    assert capsys.readouterr().out.strip() == (
        f"runs of 'marstrav': http://host:5000/#/experiments/{experiment_id}/runs?workflowType=machine_learning"
    )
