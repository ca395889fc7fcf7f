"""The layer rule (docs/architecture.md), read off every module's imports with ``ast``.

* physics and logic (the four packages outside their ros/ folders) import no ROS
  at all -- not rclpy, not a message package -- and no adapter or application code;
* hm440_sim is the foundation: its physics imports none of the other packages;
  hm440_tcu, hm440_observer and hm440_metrics import hm440_sim and themselves only;
* adapters (each package's ros/, and hm440_ros shared by them) import their own
  package, hm440_sim and hm440_ros, never another package's code;
* only the application (hm440/) imports across packages, and nothing imports it.

Every import counts, also those inside functions.
"""
from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("hm440", "hm440_ros", "hm440_sim", "hm440_tcu", "hm440_observer", "hm440_metrics")
PEERS = ("hm440_tcu", "hm440_observer", "hm440_metrics")
ROS_MODULES = ("rclpy", "rosidl_runtime_py", "rosidl_parser", "builtin_interfaces", "std_msgs", "sensor_msgs",
               "rosgraph_msgs", "diagnostic_msgs", "rcl_interfaces", "geometry_msgs", "ament_index_python")


def modules():
    """(dotted module name, path) of every module of the packages."""
    for package in PACKAGES:
        for folder, _, files in os.walk(os.path.join(ROOT, package)):
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    rel = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
                    yield (rel[:-len(".__init__")] if rel.endswith(".__init__") else rel), path


def imports_of(module: str, path: str) -> set[str]:
    """Every module ``module`` imports, relative imports resolved."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            found.add(target)
            found.update(f"{target}.{alias.name}" for alias in node.names)     # "from pkg import module"
    return found


def layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "hm440":
        return "application"
    if parts[0] == "hm440_ros" or parts[1:2] == ["ros"]:
        return "adapter"
    return "core"


def violations(module: str, imported: set[str]) -> list[str]:
    top, kind = module.split(".")[0], layer(module)
    out = []
    for name in sorted(imported):
        first = name.split(".")[0]
        if first == "hm440" and top != "hm440":
            out.append(f"{module} imports the application ({name})")
        if kind == "core":
            if first in ROS_MODULES:
                out.append(f"{module} (physics/logic) imports ROS ({name})")
            if first == "hm440_ros" or (first in PACKAGES and name.split(".")[1:2] == ["ros"]):
                out.append(f"{module} (physics/logic) imports an adapter ({name})")
        if first in PACKAGES and first not in ("hm440", "hm440_ros", top):
            if top == "hm440_sim":
                out.append(f"{module} (the foundation) imports {first} ({name})")
            elif top in PEERS and first != "hm440_sim":
                out.append(f"{module} imports its peer {first} ({name}): only the application crosses packages")
            elif top == "hm440_ros" and first != "hm440_sim":
                out.append(f"{module} (shared ROS plumbing) imports {first} ({name})")
    return out


ALL = list(modules())


def test_the_tree_has_the_three_layers():
    kinds = {layer(m) for m, _ in ALL}
    assert kinds == {"core", "adapter", "application"}
    for package in ("hm440_sim", "hm440_tcu", "hm440_observer", "hm440_metrics"):
        assert os.path.isfile(os.path.join(ROOT, package, "ros", "__init__.py")), package


@pytest.mark.parametrize("module,path", ALL, ids=[m for m, _ in ALL])
def test_imports_point_down(module, path):
    assert violations(module, imports_of(module, path)) == []


@pytest.mark.parametrize("module,imported,expected", [
    ("hm440_sim.powertrain", {"rclpy.node"}, "imports ROS"),
    ("hm440_tcu.tcu", {"sensor_msgs.msg"}, "imports ROS"),
    ("hm440_metrics.bag.writer", {"rclpy.serialization"}, "imports ROS"),
    ("hm440_sim.scenario", {"hm440_tcu.controllers"}, "the foundation"),
    ("hm440_tcu.tcu", {"hm440_observer.estimator"}, "peer"),
    ("hm440_metrics.shifts", {"hm440_sim.powertrain"}, None),
    ("hm440_observer.thau", {"hm440_ros.common"}, "adapter"),
    ("hm440_tcu.ros.node", {"hm440_metrics.ros.recorder"}, "peer"),
    ("hm440_tcu.ros.node", {"hm440_ros.pairing", "rclpy.node", "hm440_sim.topics"}, None),
    ("hm440_sim.ros.plant_node", {"hm440.stack"}, "application"),
    ("hm440.cli", {"hm440_tcu.controllers", "hm440_metrics.bag", "rclpy"}, None),
])
def test_the_rule_catches_what_it_should(module, imported, expected):
    """The checker itself: each kind of violation is found, allowed imports pass."""
    found = violations(module, imported)
    if expected is None:
        assert found == []
    else:
        assert found and all(expected in f for f in found), found
