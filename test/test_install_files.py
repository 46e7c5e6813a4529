"""The install routes' files agree: requirements.txt (colcon route) lists setup.py's install_requires,
package.xml declares what the launch file imports."""
from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _install_requires() -> list[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return [ast.literal_eval(e) for e in node.value.elts]  # type: ignore[attr-defined]
    raise AssertionError("setup.py has no install_requires")


def test_requirements_match_setup() -> None:
    lines = [ln.strip() for ln in (REPO / "requirements.txt").read_text().splitlines()]
    assert sorted(ln for ln in lines if ln and not ln.startswith("#")) == sorted(_install_requires())


def test_package_xml_declares_the_launch_imports() -> None:
    deps = {e.text for e in ET.parse(REPO / "package.xml").getroot().iter("exec_depend")}
    source = (REPO / "launch" / "segmenter.launch.py").read_text()
    for module, key in (("launch", "launch"), ("launch_ros", "launch_ros"),
                        ("ament_index_python", "ament_index_python")):
        assert f"from {module}" in source and key in deps, key
