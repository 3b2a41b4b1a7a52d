"""The package layout: each folder is one room, and the rooms import each other without a cycle."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

# Which rooms a room may import. A room missing here imports only itself.
ALLOWED = {
    "core": set(),
    "gpu": {"core", "gpu_shaders"},
    "blender": {"core"},
    "ui": {"core", "gpu", "blender", "gpu_shaders"},
    "cli": {"core", "gpu", "blender", "ui", "version"},
    "dev": {"core", "gpu", "blender", "ui", "cli", "version"},
    "registry": {"ui", "blender", "cli", "gpu_shaders"},
    "operators": {"core", "gpu", "blender", "ui", "cli"},
    "gpu_shaders": {"core"},
    "root": {"operators", "registry"},
}


def room_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[0] == "addon":
        return parts[1] if len(parts) > 2 else {"__init__": "root"}.get(parts[1], parts[1])
    return parts[0] if len(parts) > 1 else "root"


def imported_rooms(path: Path) -> set[str]:
    """Rooms that ``path`` imports with relative imports (resolved against its package)."""
    pkg = list(path.relative_to(ROOT).parent.parts)
    rooms = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg[: len(pkg) - node.level + 1] + (node.module.split(".") if node.module else [])
            for alias in node.names:
                target = [*base, alias.name]
                rooms.add(target[1] if target[0] == "addon" else target[0])
    return rooms


def product_files() -> list[Path]:
    files = [ROOT / "__init__.py"]
    for folder in ("addon", "operators", "gpu_shaders"):
        files += sorted((ROOT / folder).rglob("*.py"))
    return files


def test_every_room_imports_only_the_rooms_below_it():
    wrong = []
    for path in product_files():
        room = room_of(path)
        for other in imported_rooms(path) - {room}:
            if other not in ALLOWED.get(room, set()):
                wrong.append(f"{path.relative_to(ROOT)} ({room}) imports {other}")
    assert not wrong, "\n".join(wrong)


def test_allowed_imports_have_no_cycle():
    # Depth-first search over ALLOWED: a room reached again while on the stack is a cycle.
    state: dict[str, int] = {}

    def visit(room: str, stack: list[str]) -> None:
        state[room] = 1
        for other in ALLOWED.get(room, set()):
            assert state.get(other) != 1, " -> ".join([*stack, room, other])
            if other not in state:
                visit(other, [*stack, room])
        state[room] = 2

    for room in ALLOWED:
        if room not in state:
            visit(room, [])


def test_the_rooms_are_the_documented_ones():
    rooms = {p.name for p in (ROOT / "addon").iterdir() if p.is_dir() and p.name != "__pycache__"}
    assert rooms == {"core", "gpu", "blender", "ui", "cli", "dev"}
    readme = (ROOT / "README.md").read_text()
    for room in rooms:
        assert f"`addon/{room}/`" in readme, f"README's layout table misses addon/{room}/"
