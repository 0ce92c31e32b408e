"""Every ROS package a package of src/ imports or launches is a dependency in its package.xml.

colcon orders builds, and rosdep / a release install dependencies, from
package.xml alone: a missing entry works in this workspace by accident and
fails elsewhere. Read with ``ast`` (imports anywhere in a module, function
bodies too) and from the ``package="..."`` of launch files; a name counts as
a ROS package if it is one of src/ or in the ament index.
"""

import ast
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUNTIME = ("depend", "exec_depend")


def _packages() -> dict[str, Path]:
    return {p.parent.name: p.parent for p in sorted((ROOT / "src").glob("*/package.xml"))}


def _declared(pkg_dir: Path) -> set[str]:
    root = ET.parse(pkg_dir / "package.xml").getroot()
    return {e.text.strip() for tag in RUNTIME for e in root.iter(tag) if e.text}


def _used(pkg_dir: Path) -> dict[str, str]:
    """Top-level names the package's modules import or its launch files start -> one place each."""
    used = {}
    for f in sorted(pkg_dir.rglob("*.py")):
        rel = f.relative_to(pkg_dir)
        if rel.parts[0] in ("test", "build") or f.name == "setup.py":
            continue
        tree = ast.parse(f.read_text(), str(f))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
                names = [node.module]
            elif (
                f.name.endswith(".launch.py")
                and isinstance(node, ast.keyword)
                and node.arg == "package"
                and isinstance(node.value, ast.Constant)
            ):
                names = [node.value.value]
            else:
                continue
            for n in names:
                used.setdefault(n.split(".")[0], f"{rel}:{node.lineno}")
    return used


def _ros_packages(src: set[str]) -> set[str]:
    ament = pytest.importorskip("ament_index_python.packages", reason="ROS 2 not sourced")
    return src | set(ament.get_packages_with_prefixes())


@pytest.mark.parametrize("name", sorted(_packages()))
def test_package_xml_lists_what_the_package_uses(name):
    pkgs = _packages()
    ros = _ros_packages(set(pkgs))
    missing = {
        n: where
        for n, where in _used(pkgs[name]).items()
        if n in ros and n != name and n not in _declared(pkgs[name])
    }
    assert not missing, f"src/{name}/package.xml lacks <exec_depend> for " + ", ".join(
        f"{n} (used at {w})" for n, w in sorted(missing.items())
    )
