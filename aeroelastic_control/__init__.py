"""Glue of the aeroelastic control stack: scenarios, runner, CLI, ROS adapters."""

__version__ = "0.1.0"
