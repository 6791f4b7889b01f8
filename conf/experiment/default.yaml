# @package _global_
# What `dvc repro` runs on a 2-core CPU: the whole table in under 45 minutes.
experiment_name: default
