"""The package's layers: data flows one way through the loop's blocks, so no module imports
from a layer above its own (read from the import graph of the sources, module-level and
function-level imports alike); and the registry names controllers without importing them."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "quadmpc"

LAYERS = (
    ("quadmpc.validation", "quadmpc._numba", "quadmpc._callable"),
    ("quadmpc.model",),
    ("quadmpc.trajectories", "quadmpc.paths"),
    ("quadmpc.environment",),
    ("quadmpc.plants",),
    ("quadmpc.estimation",),
    ("quadmpc.controllers",),  # a controller may fly on an estimate, never the reverse
    ("quadmpc.simulation",),
    ("quadmpc.config", "quadmpc.scenarios", "quadmpc.scenario_limits", "quadmpc.catalog"),
    ("quadmpc.outputs",),
    # the C export flies scenarios (simulation, controllers) and writes folders (outputs)
    ("quadmpc.experiments", "quadmpc.export"),
    # the build-time compile flies the built-in scenarios: it sits on top, beside the CLI
    ("quadmpc.cli", "quadmpc.cli_arguments", "quadmpc.cli_parsers", "quadmpc.cli_agility",
     "quadmpc.precompile"),
)
"""Bottom first. A module belongs to the layer of the longest prefix naming it. Modules of
one layer may import each other; the package root (``quadmpc``: its version and lazy public
names) may be imported from anywhere."""


def layer_of(module: str) -> int:
    best, found = -1, None
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, found = len(prefix), index
    assert found is not None, f"{module} is in no layer of LAYERS: place it there"
    return found


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """Every quadmpc module ``path`` imports, anywhere in it (a ``from package import
    name`` counts as the submodule when ``name`` is one)."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                is_module = (PACKAGE.parent / (sub.replace(".", "/") + ".py")).exists() or (
                    PACKAGE.parent / sub.replace(".", "/") / "__init__.py").exists()
                found.add(sub if is_module else target)
    return {name for name in found if name == "quadmpc" or name.startswith("quadmpc.")}


def upward_imports(root: Path = PACKAGE) -> list[str]:
    wrong = []
    for path in sorted(root.rglob("*.py")):
        module = module_name(path)
        if module == "quadmpc":
            continue
        for target in sorted(imports(path)):
            if target != "quadmpc" and layer_of(target) > layer_of(module):
                wrong.append(f"{module} imports {target}")
    return wrong


def test_no_module_imports_from_a_layer_above_it():
    assert upward_imports() == []


def test_an_upward_import_is_caught(tmp_path, monkeypatch):
    # the check itself can fail: the model importing the simulator is reported
    dynamics = PACKAGE / "model" / "dynamics.py"
    text = dynamics.read_text()
    assert "quadmpc.model.dynamics imports quadmpc.simulation.flight" not in upward_imports()
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: (
        text + "\n\ndef _late():\n    from ..simulation.flight import fly\n"
        if self == dynamics else Path.read_bytes(self).decode()))
    assert upward_imports() == ["quadmpc.model.dynamics imports quadmpc.simulation.flight"]


@pytest.mark.parametrize("module", ["quadmpc.controllers.registry"])
def test_the_registry_imports_no_controller(module):
    probe = (f"import sys, {module}; "
             "print(sorted(m for m in sys.modules if m.startswith('quadmpc.controllers.')))")
    loaded = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True,
                            text=True, cwd=PACKAGE.parents[1],
                            env={"PYTHONPATH": str(PACKAGE.parent), "PATH": ""}).stdout
    assert eval(loaded) == ["quadmpc.controllers.interface", "quadmpc.controllers.registry"]


def test_a_factory_registered_by_name_flies_at_the_mpc_period():
    from quadmpc.controllers.registry import (CONTROLLERS, ControllerEntry,
                                              controller_sample_time, make_controller)
    from quadmpc.scenarios import builtin

    def factory(scenario):
        return ("built", scenario.name)

    CONTROLLERS["my-law"] = factory
    try:
        scenario = builtin("hover").with_(controller="my-law")
        assert make_controller(scenario) == ("built", "hover")
        assert controller_sample_time(scenario) == scenario.mpc.period
        assert CONTROLLERS.entry("my-law") == ControllerEntry(factory)
    finally:
        del CONTROLLERS["my-law"]
    assert "my-law" not in CONTROLLERS


def test_what_the_cache_digest_leaves_out_no_kernel_can_reach():
    """``_numba/cache.py`` keeps the compile caches when only KERNEL_FREE files change:
    sound while no module it digests imports them and none of them compiles."""
    from quadmpc._numba.cache import KERNEL_FREE, digested_sources

    left_out = {module_name(PACKAGE / name) for name in KERNEL_FREE}
    digested = set(digested_sources(PACKAGE))
    every = list(PACKAGE.rglob("*.py"))
    assert digested and len(digested) < len(every)
    for path in every:
        found = imports(path)
        if path in digested:
            reached = {m for m in found for out in left_out
                       if m == out or m.startswith(out + ".")}
            assert not reached, f"{path.relative_to(PACKAGE)} imports {sorted(reached)}"
        else:
            compiles = {m for m in found if m.startswith("quadmpc._numba")}
            compiles |= set(re.findall(r"^\s*(?:import|from)\s+(numba)\b", path.read_text(),
                                       re.M))
            assert not compiles, f"{path.relative_to(PACKAGE)} uses {sorted(compiles)}"


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Each module of the package -> the package's modules it imports (anywhere in it);
    the package root is left out (its lazy names import nothing on import)."""
    graph = {module_name(path): imports(path) for path in sorted(root.rglob("*.py"))}
    return {module: {t for t in found if t in graph and t != "quadmpc" and t != module}
            for module, found in graph.items() if module != "quadmpc"}


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted:
    every one is a set of modules that import each other, directly or around a loop."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(node: str) -> None:  # recursion depth: the longest import chain, ~20
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(cycles)


def test_no_import_cycles():
    assert import_cycles(import_graph()) == []


def test_an_import_cycle_is_caught():
    # the check itself can fail: a loop of three, a pair and a module alone
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"e"}, "e": {"d", "a"}, "f": set()}
    assert import_cycles(graph) == [["a", "b", "c"], ["d", "e"]]
    real = import_graph()
    real["quadmpc.model.params"] = real["quadmpc.model.params"] | {"quadmpc.model.dynamics"}
    assert any({"quadmpc.model.params", "quadmpc.model.dynamics"} <= set(cycle)
               for cycle in import_cycles(real))
