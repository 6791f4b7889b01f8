"""Odometry settings (conf/odometry): defined with the other config schemas in marstrav.configs."""

from marstrav.configs.odometry import INITIAL_GUESSES, SOURCES, MetricsConfig, OdometryConfig  # noqa: F401
