"""Fixtures for tests and benchmarks, never imported by a stage: synthetic inputs with
known answers.

lidar_bag   an analytic LiDAR world written as a bag with ground truth (odometry)
dataset     a small sharded dataset whose label is a function of the geometry
terrain     a terrain product from a bare height grid (simulator)
"""
