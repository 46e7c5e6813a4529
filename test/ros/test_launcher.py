"""The Fast DDS profile the package's processes use (no rclpy needed)."""
from __future__ import annotations

from pathlib import Path

from cropweed_ros.ros.launcher import USE_QOS_FROM_XML, loopback_env, use_shipped_dds_profile


def test_the_shipped_profile_comes_with_its_reader_policy() -> None:
    env: dict[str, str] = {}
    profile = use_shipped_dds_profile(env)
    assert profile is not None and Path(profile).name == "fastdds_shm.xml" and Path(profile).is_file()
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == profile
    assert env[USE_QOS_FROM_XML] == "1"  # else rmw_fastrtps ignores the profile's DYNAMIC readers
    assert "<historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>" in Path(profile).read_text()


def test_a_profile_of_the_users_own_is_left_alone() -> None:
    env = {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}
    assert use_shipped_dds_profile(env) == "/etc/mine.xml"
    assert env == {"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"}
    env2 = {USE_QOS_FROM_XML: "0"}
    use_shipped_dds_profile(env2)
    assert env2[USE_QOS_FROM_XML] == "0"  # an explicit choice is kept


def test_loopback_env_stays_on_loopback_in_a_domain_of_its_own() -> None:
    env = loopback_env({}, domain_id=42)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["ROS_DOMAIN_ID"] == "42"
    assert env[USE_QOS_FROM_XML] == "1"
