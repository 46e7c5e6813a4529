"""Helpers of the ROS tests (not a test module): start the segmenter as its own process."""
from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

from cropweed_ros.ros.launcher import Executable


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
