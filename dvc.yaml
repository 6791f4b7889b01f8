# Every stage reads its config from params.yaml (the composition of conf/):
# `make params` rewrites it; `dvc exp run -S key=value` composes and runs.
vars:
  - hydra: -cd . -cn params hydra.run.dir=. hydra.output_subdir=null hydra/job_logging=stdout

stages:
  terrain:
    foreach: ${terrains}
    do:
      cmd: python pipelines/terrain.py ${hydra} only=${key}
      deps:
        - pipelines/terrain.py
        - src/marstrav/terrain
        - src/marstrav/reporting/terrain_figure.py
      params:
        - seed
        - world
        - terrains.${key}
      outs:
        - ${paths.terrain}/${key}
        - ${paths.figures}/terrain_${key}.png:
            cache: false
      metrics:
        - ${paths.reports}/metrics/terrain_${key}.json:
            cache: false

  terrain_report:
    cmd: python pipelines/terrain_report.py ${hydra}
    deps:
      - pipelines/terrain_report.py
      - ${paths.terrain}
    params:
      - terrains
    metrics:
      - ${paths.reports}/terrain.json:
          cache: false
