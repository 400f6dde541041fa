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
        "import numpy\nfrom protocol import codec\n\ndef f():\n    from ground_station.planner import make_plan\n")
    (tmp_path / "protocol" / "leak.py").write_text("import simulator.world as w\n")
    (tmp_path / "simulator" / "fine.py").write_text("from .world import World\nfrom protocol.scene import load_scene\n")
    assert violations(tmp_path) == ["protocol/leak.py:1 imports simulator",
                                    "uav_agent/sneaky.py:5 imports ground_station"]
