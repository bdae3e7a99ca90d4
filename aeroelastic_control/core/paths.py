"""Where the package's data lives: the directory that holds ``config/`` (scenarios, parameters, kernels)."""

from __future__ import annotations

import os
import sys


def package_root() -> str:
    """Directory holding ``config/`` (the source tree, or the installed share dir)."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if os.path.isdir(os.path.join(here, "config")):
        return here
    # Installed without the source tree: the data_files of setup.py, under the prefix of a
    # plain pip install, or the ament share directory of a colcon workspace.
    share = os.path.join(sys.prefix, "share", "aeroelastic_control")
    if os.path.isdir(os.path.join(share, "config")):
        return share
    try:
        # ROS: present in a colcon workspace only, and only needed there.
        from ament_index_python.packages import get_package_share_directory

        return get_package_share_directory("aeroelastic_control")
    except Exception:  # noqa: BLE001 - any failure means "no share dir"
        return here
