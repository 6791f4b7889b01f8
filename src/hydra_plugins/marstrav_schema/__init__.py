"""Registers marstrav's config schema in every process that composes `conf/` with Hydra.

Hydra imports each module under the ``hydra_plugins`` namespace package while it
discovers plugins, before it loads any config. `dvc exp run -S` composes conf/ in
DVC's own process (dvc.utils.hydra.compose_and_dump), which never imports marstrav;
this import is what puts ``marstrav_schema`` (named in conf/config.yaml's defaults)
into its ConfigStore. Only light modules are imported (marstrav.schema).
"""

from marstrav.schema import register

register()
