"""mls/graph.py, setup.py's entry points, config/nodes.yaml and launch/mls.launch.py agree."""
import ast
import importlib
import sys
import types
from pathlib import Path

import yaml

from mls.graph import ALL_NODES, DRIVERS, PROCESSING, RECORDER

ROOT = Path(__file__).resolve().parent.parent


def _setup_entry_points() -> dict:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no NODES dict")


def test_every_node_has_an_entry_point_that_imports():
    eps = _setup_entry_points()
    for spec in ALL_NODES:
        assert eps.get(spec.executable) == f"{spec.module}:main", spec.name
        module = importlib.import_module(spec.module)
        assert callable(module.main)


def test_every_node_has_its_parameter_section():
    doc = yaml.safe_load((ROOT / "config" / "nodes.yaml").read_text())
    for spec in DRIVERS + PROCESSING:
        assert spec.name in doc and "ros__parameters" in doc[spec.name], spec.name


def test_every_parameter_in_nodes_yaml_is_declared_by_its_node():
    from mls.ros.params import check_params_file

    for spec in DRIVERS + PROCESSING:
        module = importlib.import_module(spec.module)
        check_params_file(ROOT / "config" / "nodes.yaml", spec.name, module.PARAMS)


def test_launch_file_starts_the_graph(monkeypatch):
    made = []

    class Node:
        def __init__(self, **kw):
            made.append(kw)

    def mod(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)

    mod("launch", LaunchDescription=lambda actions: actions)
    mod("launch.actions", DeclareLaunchArgument=lambda *a, **k: ("arg", a))
    mod("launch.conditions", IfCondition=lambda x: x)
    mod("launch.substitutions", LaunchConfiguration=lambda name: f"$({name})")
    mod("launch_ros")
    mod("launch_ros.actions", Node=Node)
    mod("ament_index_python")
    mod("ament_index_python.packages", get_package_share_directory=lambda pkg: "/opt/share/" + pkg)
    ns: dict = {}
    exec(compile((ROOT / "launch" / "mls.launch.py").read_text(), "mls.launch.py", "exec"), ns)
    ns["generate_launch_description"]()
    assert [m["executable"] for m in made] == [s.executable for s in DRIVERS + PROCESSING + (RECORDER,)]
    assert all(m["package"] == "mls" for m in made)
