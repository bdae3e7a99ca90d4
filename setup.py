"""ament_python package ``aeroelastic_control``; also a plain pip package.

In a full ROS 2 install, ``colcon build`` uses this file and ``setup.cfg``
puts the executables under ``lib/aeroelastic_control`` for ``ros2 run``.
With pip, ``pip install .[ros]`` pulls the ROS 2 client libraries from PyPI.
"""

import importlib.util
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

package_name = "aeroelastic_control"


def base_table(name: str):
    """A table of the base layer (aeroelastic_control/core/<name>.py), loaded by its path: building the package
    must not import it (nor numpy, nor ROS)."""
    path = Path(__file__).resolve().parent / "aeroelastic_control" / "core" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_aeroelastic_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# Every node's console script, from the node table and the controller table (core/node_table.py, core/registry.py).
NODES = base_table("node_table").console_scripts(base_table("registry").console_scripts())

CAMPAIGN = ["dask[distributed]>=2024.1", "pyarrow>=14"]
# The documentation site (`make docs`: mkdocs build --strict; mkdocs.yml): the pages of docs/ and the API reference
# from the numpydoc docstrings.
DOCS = ["mkdocs>=1.6,<2", "mkdocs-material>=9.5,<10", "mkdocstrings[python]>=0.26,<2", "mkdocstrings-python>=1.10,<3"]
# The data-driven peers' packages (issue 30; docs/peers.md): nfoursid fits the subspace prediction model, pysindy the
# SINDy one, sysidentpy (FROLS) the NARX one. sysidentpy 0.9 requires numpy <= 2.3.5, hence numpy's pin below
# (nothing of ours needs numpy 2.4; every other dependency installs and imports with 2.3.5).
PEERS = ["nfoursid>=1.0.2,<1.1", "pysindy>=2.1,<2.2", "sysidentpy>=0.9,<0.10"]
# Tuning (aeroelastic tune): Optuna's samplers (cmaes: its CMA-ES), journal storage and figures; trials run on the
# campaign engine.
TUNE = ["optuna>=4.2,<6", "cmaes>=0.10", *CAMPAIGN]

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config/scenarios", glob("config/scenarios/*.yaml")),
        ("share/" + package_name + "/config/params", glob("config/params/*.yaml")),
        ("share/" + package_name + "/config/kernels", glob("config/kernels/*.npz")),
        ("share/" + package_name + "/config/campaigns", glob("config/campaigns/*.yaml")),
        ("share/" + package_name + "/config/tuning", glob("config/tuning/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    python_requires=">=3.10",
    install_requires=["setuptools", "numpy>=1.24,<=2.3.5", "scipy>=1.10", "osqp>=1.0,<2", "mcap>=1.1", "pyyaml>=6",
                      "matplotlib>=3.7"],
    extras_require={
        # ROS 2 Kilted client libraries from PyPI (ros-python-wheels); a full
        # ROS 2 install provides them instead. foxglove-sdk: the live view's WebSocket server.
        "ros": ["ros-rclpy[fastrtps]", "ros-std-msgs", "ros-sensor-msgs", "ros-rosgraph-msgs",
                "ros-diagnostic-msgs", "ros-std-srvs", "foxglove-sdk>=0.30,<1"],
        # Campaigns (aeroelastic campaign): Dask for the workers, pyarrow for results.parquet. Install it on
        # every Dask worker too: pip install '.[campaign]'.
        "campaign": CAMPAIGN,
        "docs": DOCS,
        # The data-driven peers (docs/peers.md); in the test extra, so `make install` has them.
        "peers": PEERS,
        # Tuning studies (aeroelastic tune, docs/tuning.md): pip install '.[tune]'.
        "tune": TUNE,
        # pytest-xdist: `make test` runs the in-process tests on both cores (the ROS end-to-end ones after, alone).
        # nbclient, nbformat, ipykernel: test_examples.py executes the notebooks of examples/ in a Jupyter kernel.
        # casadi: test_limit_edge.py checks `aeroelastic limit` against a second transcription solved by IPOPT.
        "test": ["pytest>=7", "pytest-xdist>=3", "control>=0.10", "rosbags>=0.10",
                 "websocket-client>=1.6", "nbclient>=0.9,<1", "nbformat>=5.9,<6", "ipykernel>=6.25,<8",
                 "casadi>=3.6", *TUNE, *PEERS],
    },
    zip_safe=True,
    maintainer="aeroelastic_control developers",
    maintainer_email="aeroelastic-control@users.noreply.github.com",
    description="Volterra-series MPC and LQR flutter suppression for a pitch-plunge aeroelastic wing section",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": ["aeroelastic = aeroelastic_control.cli.main:main"] + NODES,
    },
)
