"""The run's Fast DDS participant profile (aeroelastic_control.dds_profile).

What it holds is read back from the file; that Fast DDS accepts it is checked in a fresh interpreter (Fast DDS
reads its profile once per process, at the first participant), against a copy with one element misspelt,
which Fast DDS must report, so that the check is known to see a rejected profile.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from aeroelastic_control import dds_profile
from aeroelastic_control.dds_profile import LEGACY_PROFILE_ENV, PROFILE_ENV, RUN_PROFILE_ENV, prepare, release

NS = {"f": "http://www.eprosima.com"}


@pytest.fixture
def clean_env(monkeypatch):
    for name in (PROFILE_ENV, LEGACY_PROFILE_ENV, RUN_PROFILE_ENV):
        monkeypatch.delenv(name, raising=False)


def discovery(path: str) -> dict[str, float]:
    config = ET.parse(path).getroot().find(".//f:discovery_config", NS)

    def seconds(element) -> float:
        return int(element.find("f:sec", NS).text) + int(element.find("f:nanosec", NS).text) * 1e-9

    return {"count": int(config.find("f:initialAnnouncements/f:count", NS).text),
            "period": seconds(config.find("f:initialAnnouncements/f:period", NS)),
            "lease_announcement": seconds(config.find("f:leaseAnnouncement", NS))}


def test_no_profile_under_another_rmw_or_beside_one_of_the_users_own(clean_env, monkeypatch):
    assert prepare("rmw_cyclonedds_cpp") == (None, "the RMW is rmw_cyclonedds_cpp, not Fast DDS")
    for name in (PROFILE_ENV, LEGACY_PROFILE_ENV):
        monkeypatch.setenv(name, "/etc/mine.xml")
        path, why_not = prepare("rmw_fastrtps_cpp", ignore_local_endpoints=True)
        assert path is None and why_not == f"{name} is set (a Fast DDS profile of your own)"
        monkeypatch.delenv(name)


def test_the_runs_profile_announces_quickly_and_is_gone_after_release(clean_env):
    path, why_not = prepare("rmw_fastrtps_cpp")
    try:
        assert why_not == "" and os.environ[PROFILE_ENV] == os.environ[RUN_PROFILE_ENV] == path
        assert discovery(path) == {"count": 20, "period": 0.1, "lease_announcement": 0.5}
        assert "ignore_local_endpoints" not in Path(path).read_text()
    finally:
        release(path)
    assert not os.path.exists(path)
    assert PROFILE_ENV not in os.environ and RUN_PROFILE_ENV not in os.environ  # no later child sees it


def test_a_container_in_a_run_replaces_the_runs_profile_and_gives_it_back(clean_env):
    # The container inherits the run's profile: that is not one of the user's own, so it writes its own
    # (the same discovery, and its endpoints not matched with themselves), and restores the run's after.
    run, _ = prepare("rmw_fastrtps_cpp")
    try:
        container, why_not = prepare("rmw_fastrtps_cpp", ignore_local_endpoints=True)
        assert why_not == "" and container != run and os.environ[PROFILE_ENV] == container
        assert discovery(container) == discovery(run)
        assert "<name>fastdds.ignore_local_endpoints</name><value>true</value>" in Path(container).read_text()
        release(container)
        assert os.environ[PROFILE_ENV] == os.environ[RUN_PROFILE_ENV] == run
    finally:
        release(run)


FAST_DDS_READS = "import rclpy; rclpy.init(); rclpy.create_node('profile_probe').destroy_node(); rclpy.shutdown()"


def fast_dds_output(profile: Path) -> str:
    env = {k: v for k, v in os.environ.items() if k != LEGACY_PROFILE_ENV}
    done = subprocess.run([sys.executable, "-c", FAST_DDS_READS], env=dict(env, **{PROFILE_ENV: str(profile)}),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout + done.stderr


@pytest.mark.parametrize("container", [False, True], ids=["run", "container"])
def test_fast_dds_accepts_the_profile(tmp_path, container):
    pytest.importorskip("rclpy")
    good = tmp_path / "profile.xml"
    good.write_text(dds_profile.profile_xml(container))
    bad = tmp_path / "misspelt.xml"
    bad.write_text(good.read_text().replace("leaseAnnouncement>", "leaseAnnouncment>"))
    assert "XMLPARSER" in fast_dds_output(bad)
    assert "XMLPARSER" not in fast_dds_output(good)
