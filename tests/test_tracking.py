import mlflow
from omegaconf import OmegaConf

from marstrav.tracking import flatten, git_commit, stage_run


def test_flatten_gives_dotted_string_params():
    assert flatten(OmegaConf.create({"a": {"b": 1, "c": [1, 2]}, "d": "x"})) == {
        "a.b": "1", "a.c": "[1, 2]", "d": "x"}


def test_stage_run_is_tagged_with_commit_and_stage(tmp_path):
    cfg = OmegaConf.create({"experiment_name": "smoke", "tracking": {
        "uri": f"sqlite:///{tmp_path}/mlflow.db", "artifact_root": str(tmp_path / "art"),
        "experiment": "test"}})
    with stage_run(cfg, "terrain", params={"terrain": {"k": 0.07}}) as run:
        mlflow.log_metric("rms_slope_deg", 2.5)
    client = mlflow.tracking.MlflowClient(cfg.tracking.uri)
    stored = client.get_run(run.info.run_id)
    assert stored.data.tags["marstrav.stage"] == "terrain"
    assert stored.data.tags["git_commit"] == git_commit()[0]
    assert stored.data.params == {"terrain.k": "0.07"}
    assert stored.data.metrics == {"rms_slope_deg": 2.5}
    assert stored.info.artifact_uri.startswith((tmp_path / "art").as_uri())
