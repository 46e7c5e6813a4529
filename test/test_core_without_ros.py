"""The core must import and run without rclpy or ROS message packages installed."""
from __future__ import annotations

import subprocess
import sys
import textwrap

CORE = ["cropweed_ros", "cropweed_ros.types", "cropweed_ros.config", "cropweed_ros.cli",
        "cropweed_ros.model.network", "cropweed_ros.model.artifact", "cropweed_ros.model.inference",
        "cropweed_ros.model.bench"]


def test_core_imports_with_ros_blocked() -> None:
    code = textwrap.dedent(f"""
        import importlib, importlib.abc, sys
        BLOCK = ("rclpy", "sensor_msgs", "nav_msgs", "geometry_msgs", "std_msgs",
                 "visualization_msgs", "diagnostic_msgs", "rosidl_runtime_py")
        class Blocker(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in BLOCK:
                    raise ImportError("blocked for test: " + name)
                return None
        sys.meta_path.insert(0, Blocker())
        for mod in {CORE!r}:
            importlib.import_module(mod)
        import pkgutil, cropweed_ros
        for info in pkgutil.walk_packages(cropweed_ros.__path__, "cropweed_ros."):
            if not info.name.startswith("cropweed_ros.ros"):
                importlib.import_module(info.name)
        assert not any(m.split(".")[0] in BLOCK for m in sys.modules), "a ROS module was imported"
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")
