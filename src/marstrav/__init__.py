"""marstrav: self-supervised traversability costmaps for Mars rovers.

HiRISE (or procedural) terrain -> MuJoCo rover -> ROS 2 bags -> KISS-ICP odometry
-> IMU traversability-cost labels -> PointPillars + ResNet-FPN + DINOv3/FiLM network.
"""

__version__ = "0.1.0"
