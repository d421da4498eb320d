"""The package's import graph: data flows one way through the layers (README, "Layout"),
and no two modules import each other, directly or around a circle. Every import counts,
also one inside a function (a lazy import is still a dependency)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "marlmpc"

# Layer of each top-level module or subpackage; a module may import only from its own
# layer's package or from lower layers (utilities: the standard library and nothing of
# marlmpc above them).
LAYERS = {
    "quiet": 0,
    "errors": 0,
    "resources": 0,
    "hostcpu": 0,
    "dynamics": 1,
    "mpc": 2,
    "policies": 3,
    "envs": 4,
    "mappo": 5,
    "eval": 6,
    "viz": 6,
    "deploy": 7,
    "api": 8,
    "cli": 8,
}
# The package's own __init__ is the front door: it installs marlmpc.quiet and hands
# marlmpc.<name> to marlmpc.api on first use.
FRONT_DOOR = "marlmpc"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, name: str) -> set[str]:
    """marlmpc modules that ``path`` imports (``from marlmpc.x import y`` counts as
    marlmpc.x.y when that is a module, else marlmpc.x)."""
    tree = ast.parse(path.read_text())
    is_package = path.name == "__init__.py"
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "marlmpc"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.split(".")[0] != "marlmpc":
                continue
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.add(sub if sub in MODULES else module)
    found.discard(name)
    return {m for m in found if m in MODULES}


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
GRAPH = {name: _imports(path, name) for name, path in MODULES.items()}


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return None if len(parts) < 2 else LAYERS.get(parts[1])


def test_every_top_level_part_has_a_layer():
    parts = {m.split(".")[1] for m in MODULES if m != FRONT_DOOR}
    assert parts <= set(LAYERS), f"no layer for {sorted(parts - set(LAYERS))}"


def test_no_module_imports_from_a_layer_above_its_own():
    bad = []
    for module, targets in GRAPH.items():
        if module == FRONT_DOOR:
            continue
        for target in targets:
            if target == FRONT_DOOR:  # __version__
                continue
            if _layer(target) > _layer(module):
                bad.append(f"{module} -> {target}")
    assert not bad, "imports from a higher layer:\n" + "\n".join(sorted(bad))


def test_siblings_of_one_layer_do_not_import_each_other():
    pairs = [
        f"{a} <-> {b}"
        for a, targets in GRAPH.items()
        for b in targets
        if a.split(".")[:2] != b.split(".")[:2] and a in GRAPH.get(b, ())
    ]
    assert not pairs, "\n".join(sorted(set(pairs)))


def test_the_import_graph_has_no_circles():
    done, path, circles = set(), [], []

    def visit(node: str) -> None:
        if node in path:
            circles.append(" -> ".join(path[path.index(node) :] + [node]))
            return
        if node in done:
            return
        path.append(node)
        for nxt in sorted(GRAPH[node]):
            visit(nxt)
        path.pop()
        done.add(node)

    for module in sorted(GRAPH):
        visit(module)
    assert not circles, "circular imports:\n" + "\n".join(circles)


@pytest.mark.parametrize("module", ["marlmpc", "marlmpc.mpc", "marlmpc.dynamics.rover"])
def test_the_mpc_layer_imports_no_simulator(module):
    """``marlmpc.mpc`` for one's own dynamics pulls in neither crazyflow nor MuJoCo (the
    quadrotor model, whose coefficients are crazyflow's, does on first use)."""
    import subprocess
    import sys

    code = (
        f"import sys, {module}; heavy = [m for m in ('crazyflow', 'mujoco') if m in sys.modules];"
        " print(heavy); sys.exit(1 if heavy else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
