"""Write constraints.txt: every package of a venv with cropweed_ros[ros,test] installed, pinned.

Refresh the lock (then run .ci/run and commit constraints.txt if it passes):

    python3 -m venv /tmp/lockenv && /tmp/lockenv/bin/pip install -c constraints.txt "torch" ".[ros,test]" \\
        --upgrade --upgrade-strategy eager && /tmp/lockenv/bin/python scripts/lock.py > constraints.txt

torch stays on the CPU build this machine installs from local disk (``torch==X`` without the
``+cpu`` label, which pip matches either way).
"""
from __future__ import annotations

import importlib.metadata as md

SKIP = {"cropweed_ros", "pip", "setuptools"}


def main() -> None:
    pins: dict[str, str] = {}
    for dist in md.distributions():
        # the ROS wheels carry extra egg-info metadata under other names: only real installs count
        if not str(getattr(dist, "_path", "")).endswith(".dist-info"):
            continue
        name = dist.metadata["Name"]
        if name and name not in SKIP:
            pins[name.lower()] = dist.version.split("+")[0]
    print("# The lock: every runtime and test dependency at the versions CI passed with.")
    print("# Made by scripts/lock.py (its docstring has the refresh command). Do not edit by hand.")
    for name in sorted(pins):
        print(f"{name}=={pins[name]}")


if __name__ == "__main__":
    main()
