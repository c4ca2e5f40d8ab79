"""The package layout's rules (#30), read from the import statements of the source tree (function-level imports
included): imports point down the layers, never up and never across between packages of one layer; no module
imports itself round a cycle; and the env's configuration loads no simulator."""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"monopick": "monopick", "kernels": "monopick.kernels", "scenes": "monopick.scenes"}
"""Source folder -> the package it ships as."""
LAYERS = {
    "kernels": 0, "scenes": 0,
    "render": 1,
    "sim": 2,
    "rl": 3, "diff": 3,
    "training": 4,
    "integrations": 5,
}  # fmt: skip
"""Sub-package of monopick -> its layer; the modules at monopick's top level (the applications) are one layer above
them all."""
APPLICATIONS = max(LAYERS.values()) + 1


def modules() -> dict[str, Path]:
    """Every module of the source tree by its dotted name (a package by its ``__init__.py``)."""
    found = {}
    for folder, package in SOURCES.items():
        for path in (ROOT / folder).rglob("*.py"):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            found[".".join((package, *parts)).removesuffix(".__init__")] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of ``known`` that module ``name`` (file ``path``) imports, wherever in the file."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            target = ".".join([*base, *([node.module] if node.module else [])])
            submodules = {f"{target}.{alias.name}" for alias in node.names} & known
            found.update(submodules or {target})
    return {module for module in found if module in known and module != name}


def alias_target(path: Path) -> str | None:
    """The module an old-path alias re-exports (its docstring begins "Moved to"), else ``None``."""
    tree = ast.parse(path.read_text())
    if not (ast.get_docstring(tree) or "").startswith("Moved to"):
        return None
    (star,) = [n for n in tree.body if isinstance(n, ast.ImportFrom) and n.names[0].name == "*"]
    return f"monopick.{star.module}"


def layer(module: str) -> tuple[int, str]:
    """(layer, package) of ``module``; the applications' package is ``monopick`` itself."""
    parts = module.split(".")
    if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS):
        return LAYERS[parts[1]], parts[1]
    return APPLICATIONS, "monopick"


def graph() -> dict[str, set[str]]:
    """Module -> the modules it imports, with every old-path alias replaced by the module it re-exports."""
    found = modules()
    aliases = {name: alias_target(path) for name, path in found.items()}
    resolve = {name: target or name for name, target in aliases.items()}
    return {
        name: {resolve[m] for m in imports(name, path, set(found))} - {name}
        for name, path in found.items()
        if aliases[name] is None
    }


def test_imports_point_down_the_layers_and_never_across_a_layer():
    wrong = []
    for module, targets in graph().items():
        for target in targets:
            (low, low_package), (high, high_package) = layer(target), layer(module)
            if low > high or (low == high and low_package != high_package):
                wrong.append(f"{module} -> {target}")
    assert not wrong, f"imports that point up or across: {sorted(wrong)}"


def test_no_module_imports_itself_round_a_cycle():
    edges = graph()
    state: dict[str, str] = {}  # "open" while on the search path, "done" once all its imports are searched

    def search(module: str, path: list[str]) -> list[str] | None:
        state[module] = "open"
        for target in sorted(edges.get(module, ())):
            if state.get(target) == "open":
                return [*path, module, target]
            if target not in state and (cycle := search(target, [*path, module])):
                return cycle
        state[module] = "done"
        return None

    for module in sorted(edges):
        if module not in state:
            assert (cycle := search(module, [])) is None, " -> ".join(cycle)


def test_the_env_config_imports_no_simulator():
    code = (
        "import sys; import monopick.sim.config; "
        "print(sorted({'warp', 'torch', 'newton', 'mujoco', 'numpy'} & {m.split('.')[0] for m in sys.modules}))"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "[]", f"importing monopick.sim.config loads {loaded.strip()}"
