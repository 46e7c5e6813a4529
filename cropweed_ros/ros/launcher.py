"""Find the ``segmenter`` executable the way ``ros2 run cropweed_ros segmenter`` does.

``ros2 run`` looks the package up in the ament index (``AMENT_PREFIX_PATH``) and runs
``<prefix>/lib/<package>/<executable>``. Editable (pip) installs are not in the index; then the
console script on ``PATH`` is used, and as the last resort ``python -m cropweed_ros.ros.entry`` (the segmenter).
:class:`Executable` says which of these was used.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..resources import find_resource

__all__ = ["Executable", "resolve_executable", "NodeProcess", "loopback_env", "use_shipped_dds_profile", "PROFILE_VARS", "USE_QOS_FROM_XML",
           "AMENT", "PATH", "MODULE"]

PACKAGE = "cropweed_ros"
AMENT, PATH, MODULE = "ament index", "console script on PATH", "python -m"
_MODULES = {"segmenter": "cropweed_ros.ros.entry", "stamper": "cropweed_ros.ros.stamper"}


@dataclass(frozen=True)
class Executable:
    """A command line that starts the node, and how it was found (AMENT, PATH or MODULE)."""

    argv: tuple[str, ...]
    how: str

    def describe(self) -> str:
        return f"{' '.join(self.argv)} (found via {self.how})"


def _ament_lookup(package: str, executable: str) -> Path | None:
    if not os.environ.get("AMENT_PREFIX_PATH"):
        return None
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        return None
    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, ValueError, LookupError):
        return None
    path = prefix / "lib" / package / executable
    return path if path.is_file() and os.access(path, os.X_OK) else None


def resolve_executable(executable: str = "segmenter", package: str = PACKAGE) -> Executable:
    """The ``executable`` of ``package``: ament index first, then PATH, then ``python -m``."""
    found = _ament_lookup(package, executable)
    if found is not None:
        return Executable((str(found),), AMENT)
    on_path = shutil.which(executable, path=os.pathsep.join(
        [str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if on_path is not None:
        return Executable((on_path,), PATH)
    module = _MODULES.get(executable)
    if module is None:
        raise FileNotFoundError(f"{package}/{executable}: not in the ament index (AMENT_PREFIX_PATH), "
                                f"not on PATH, and no module known for it")
    return Executable((sys.executable, "-m", module), MODULE)


#: the environment variables Fast DDS reads its XML profiles from (the older name first)
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


#: makes rmw_fastrtps take the history memory policy and publish mode from the XML profile
USE_QOS_FROM_XML = "RMW_FASTRTPS_USE_QOS_FROM_XML"


def use_shipped_dds_profile(env: MutableMapping[str, str] | None = None) -> str | None:
    """Point Fast DDS at the shipped profile (``config/fastdds_shm.xml``: a 64 MiB shared-memory
    segment; readers that free each sample once taken) in ``env`` (default: this process's
    environment, before ``rclpy.init``) unless a profile is set already; returns the profile in
    effect. With the shipped profile, ``RMW_FASTRTPS_USE_QOS_FROM_XML=1`` too (unless set), without
    which rmw_fastrtps ignores the profile's reader memory policy: one rejected 6000x4000 image then
    left the segmenter about 90 MB larger for good instead of within 30 MB of where it was.

    Needed by every process that publishes camera-sized messages: with the default 512 KiB segment
    a 512x384 RGB+NIR image does not fit, and the participant's other writers stall behind it. In a
    lockstep replay without it, the odometry after an image reached the segmenter 0.75 s and more
    late, and frames lost their pose (``cropweed fieldtest --via-node``: 3 of 5 runs).
    """
    env = os.environ if env is None else env
    for var in PROFILE_VARS:
        if env.get(var):
            return env[var]
    try:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(find_resource("config", "fastdds_shm.xml"))
    except Exception:  # not installed with its config: Fast DDS's defaults
        return None
    env.setdefault(USE_QOS_FROM_XML, "1")
    return env["FASTRTPS_DEFAULT_PROFILES_FILE"]


def loopback_env(base: Mapping[str, str] | None = None, domain_id: int | None = None) -> dict[str, str]:
    """Environment for a process that starts rclpy: DDS on loopback in a domain of its own, and
    the shipped Fast DDS profile (larger shared-memory segment for big images)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else 1 + os.getpid() % 100)
    use_shipped_dds_profile(env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


class NodeProcess:
    """The segmenter in a subprocess with its output in a log file; ``stop`` sends SIGINT."""

    def __init__(self, exe: Executable, params: dict[str, object], env: dict[str, str], log: Path,
                 extra: Sequence[str] = ()) -> None:
        args = [*exe.argv, *extra, "--ros-args"]
        for k, v in params.items():
            args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
        self.log = log
        self._fh = open(log, "w")  # noqa: SIM115
        self.proc = subprocess.Popen(args, env=env, stdout=self._fh, stderr=subprocess.STDOUT)

    def output(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log.read_text()

    def wait_ready(self, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while "ready:" not in self.output():
            if self.proc.poll() is not None:
                raise AssertionError(f"segmenter exited with {self.proc.returncode}:\n{self.output()}")
            if time.monotonic() > end:
                raise AssertionError(f"segmenter not ready after {timeout} s:\n{self.output()}")
            time.sleep(0.05)

    def stop(self, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._fh.close()
        return self.proc.returncode
