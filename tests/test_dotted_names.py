"""Every dotted ``quadmpc.…`` name the docs, the README and the package's docstrings and
comments give resolves to a module or an attribute, and so does every relative Sphinx
reference (``:func:`.module.name```) in the package: a name left behind by a move fails."""

import dataclasses
import importlib
import inspect
import re
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
SOURCES = sorted((PROJECT / "src" / "quadmpc").rglob("*.py"))
TEXTS = sorted((PROJECT / "docs").rglob("*.md")) + [PROJECT / "README.md"]
DOTTED = re.compile(r"(?<![\w./-])quadmpc(?:\.[A-Za-z_]\w*)+")
RELATIVE = re.compile(r":(?:mod|func|class|meth|attr|data):`~?(\.[\w.]+)`")
NOT_NAMES = {"quadmpc.replaces": "a Parquet footer's metadata key (experiments/store.py)"}
"""Strings that read like dotted names and are not, with the reason."""


def _declared(cls, name: str) -> bool:
    """Whether instances of ``cls`` have ``name`` (a dataclass field, an annotation, or an
    attribute its methods assign)."""
    if dataclasses.is_dataclass(cls) and name in {f.name for f in dataclasses.fields(cls)}:
        return True
    if any(name in getattr(c, "__annotations__", {}) for c in cls.__mro__):
        return True
    try:
        return re.search(rf"\bself\.{name}\s*[:=]", inspect.getsource(cls)) is not None
    except (OSError, TypeError):
        return False


def resolves(name: str) -> bool:
    """``name`` is an importable module, or attributes of the longest one it starts with."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        module = ".".join(parts[:i])
        try:
            obj = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module or module.startswith(f"{exc.name}."):
                continue  # not a module: an attribute of a shorter one
            pytest.skip(f"{module} needs {exc.name}")
        for attr in parts[i:]:
            if hasattr(obj, attr):
                obj = getattr(obj, attr)
            elif inspect.isclass(obj) and _declared(obj, attr):
                return True
            else:
                return False
        return True
    return False


def _module_of(path: Path) -> str:
    parts = path.relative_to(PROJECT / "src").with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def references() -> list[tuple[str, str]]:
    """``(where, name)`` of every dotted name, relative ones made absolute."""
    found = []
    for path in SOURCES + TEXTS:
        where = path.relative_to(PROJECT)
        for number, line in enumerate(path.read_text().splitlines(), 1):
            found += [(f"{where}:{number}", m.group(0)) for m in DOTTED.finditer(line)
                      if m.group(0) not in NOT_NAMES]
    for path in SOURCES:
        module = _module_of(path)
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        text = path.read_text()
        for match in RELATIVE.finditer(text):
            number = text.count("\n", 0, match.start()) + 1
            # Sphinx looks in the module itself first, then beside it
            rel = match.group(1)
            name = (f"{module}{rel}" if resolves(f"{module}{rel}") else f"{package}{rel}")
            found.append((f"{path.relative_to(PROJECT)}:{number}", name))
    return found


def test_every_dotted_name_resolves():
    found = references()
    assert len(found) > 300  # the scan found the names: the docs name hundreds
    assert [f"{where}: {name}" for where, name in found if not resolves(name)] == []


def test_a_stale_name_is_caught():
    assert resolves("quadmpc.simulation.flight.PlantSide.advance")
    assert resolves("quadmpc.scenarios.Scenario.trajectory")  # a field without a default
    assert resolves("quadmpc.plants.rigid_body.RigidBodyPlant.record")  # set in __init__
    assert not resolves("quadmpc.simulator.PlantSide.advance")  # the module's old name
    assert not resolves("quadmpc.simulation.flight.PlantSide.advance_all")


HISTORY = re.compile(r"\b(?:[Ii]ssue|[Rr]ound)\s+\d+\b|\bbefore\s+this\s+release\b")
HISTORY_LEFT = {"src/quadmpc/controllers/lpv_mpc/_qp_kernel.py":
                "a kernel another change edits at the same time; its line goes at the merge"}
"""Files where a history reference is still allowed, with the reason."""


def test_the_docs_and_the_code_describe_what_is():
    # history (issue numbers, "since ...") belongs in CHANGELOG.md
    found = [f"{path.relative_to(PROJECT)}:{text.count(chr(10), 0, m.start()) + 1}: {m[0]}"
             for path in SOURCES + TEXTS
             if str(path.relative_to(PROJECT)) not in HISTORY_LEFT
             for text in [path.read_text()] for m in HISTORY.finditer(text)]
    assert found == []
    assert HISTORY.search("the default since issue\n13") and not HISTORY.search("13 issues")
