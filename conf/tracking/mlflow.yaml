# Embedded default: SQLite store in the repo root, artifacts beside it.
# A team points `uri` at a tracking server (http://host:5000) instead; an exported
# MLFLOW_TRACKING_URI wins over `uri` (marstrav.tracking.tracking_uri).
uri: sqlite:///mlflow.db
artifact_root: mlartifacts
experiment: marstrav
