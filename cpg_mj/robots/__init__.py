"""Robots: the RobotSpec, MJCF scanning, description files and their derivation, the registry, leg mapping, motor model."""
