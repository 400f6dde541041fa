"""The layering of design.md, read from every module's imports with ast:
``protocol`` imports no process package; ``uav_agent``, ``simulator`` and
``ground_station`` never import one another."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
PROCESSES = ("ground_station", "uav_agent", "simulator")
FORBIDDEN = {"protocol": set(PROCESSES), **{p: set(PROCESSES) - {p} for p in PROCESSES}}


def imported_packages(source: str) -> list[tuple[int, str]]:
    """(line, top-level package) of every absolute import in ``source``, wherever it stands
    (inside functions too)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[0]) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module.split(".")[0]))
    return out


def violations(root: Path) -> list[str]:
    found = []
    for package, banned in FORBIDDEN.items():
        for path in sorted((root / package).rglob("*.py")):
            for line, name in imported_packages(path.read_text()):
                if name in banned:
                    found.append(f"{path.relative_to(root)}:{line} imports {name}")
    return found


def test_the_packages_import_only_protocol_between_them():
    assert violations(ROOT) == []


def test_the_rule_catches_a_violation(tmp_path):
    for package in ("protocol", *PROCESSES):
        (tmp_path / package).mkdir()
    (tmp_path / "uav_agent" / "sneaky.py").write_text(
        "import numpy\nfrom protocol import codec\n\ndef f():\n    from ground_station.planning.planner import make_plan\n")
    (tmp_path / "protocol" / "leak.py").write_text("import simulator.world as w\n")
    (tmp_path / "simulator" / "fine.py").write_text("from .world import World\nfrom protocol.scene import load_scene\n")
    assert violations(tmp_path) == ["protocol/leak.py:1 imports simulator",
                                    "uav_agent/sneaky.py:5 imports ground_station"]


ROOMS = ("planning", "reports", "assessment", "operations")     # each may import only those before it


def room_imports(path: Path, room_root: Path) -> list[tuple[int, str]]:
    """(line, room) of every ground-station room that the module at ``path`` imports,
    relatively or as ``ground_station.<room>``."""
    here = path.relative_to(room_root).parts
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = list(here[:-1])[: len(here) - node.level]
            target = base + (node.module.split(".") if node.module else [a.name for a in node.names][:1])
            if target and target[0] in ROOMS:
                out.append((node.lineno, target[0]))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ground_station."):
            out.append((node.lineno, node.module.split(".")[1]))
    return out


def room_violations(root: Path) -> list[str]:
    gs = root / "ground_station"
    found = []
    for rank, room in enumerate(ROOMS):
        for path in sorted((gs / room).rglob("*.py")):
            for line, other in room_imports(path, gs):
                if other in ROOMS and ROOMS.index(other) > rank:
                    found.append(f"{path.relative_to(root)}:{line} imports {other}")
    return found


def test_the_ground_station_rooms_import_only_those_below():
    assert room_violations(ROOT) == []
    assert sorted(p.name for p in (ROOT / "ground_station").glob("*.py")) == ["__init__.py"]


def test_the_rooms_rule_catches_an_upward_import(tmp_path):
    for room in ROOMS:
        (tmp_path / "ground_station" / room).mkdir(parents=True)
    (tmp_path / "ground_station" / "planning" / "tour.py").write_text(
        "from .tour_search import x\nfrom ..reports.figures import plot\n")
    (tmp_path / "ground_station" / "reports" / "figures.py").write_text(
        "from ..planning import tour\nfrom ground_station.operations.cli import main\n")
    assert room_violations(tmp_path) == ["ground_station/planning/tour.py:2 imports reports",
                                         "ground_station/reports/figures.py:2 imports operations"]


def module_graph(root: Path) -> dict[str, set[str]]:
    """Every project module's imports of other project modules (wherever they stand)."""
    names = {".".join(p.relative_to(root).with_suffix("").parts).removesuffix(".__init__"): p
             for pkg in ("protocol", *PROCESSES) for p in (root / pkg).rglob("*.py")}
    graph = {}
    for name, path in names.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                candidates = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            edges |= {c for c in candidates if c in names and c != name}
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    found, state = [], {}

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                found.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2
    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    return found


def test_no_module_imports_itself_round_a_circle():
    graph = module_graph(ROOT)
    assert "ground_station.planning.wall_rows" in graph and "protocol.geojson" in graph
    assert cycles(graph) == []
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c", "a"]]
