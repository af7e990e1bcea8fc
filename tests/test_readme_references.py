"""A pointer into the README by section (``README "Set-up"``), wherever it is written (the
package, tests, docs, pyproject, CI scripts), names a heading the README still has: the
landing page moved most sections into docs/, and a pointer left behind fails here."""

import re
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
POINTER = re.compile(r"README(?:'s)?,?\s+[\"“]([^\"”\n]+)[\"”]")
PLACES = ["src", "tests", "docs", "benchmarks", "examples", ".ci"]
FILES = ["pyproject.toml", "setup.py", "README.md"]


def headings() -> set[str]:
    return {m.group(1).strip() for m in re.finditer(r"^#+\s+(.+)$",
                                                    (PROJECT / "README.md").read_text(), re.M)}


def pointers() -> list[tuple[str, str]]:
    paths = [p for place in PLACES for p in (PROJECT / place).rglob("*")
             if p.is_file() and "__pycache__" not in p.parts and p.suffix not in {".png", ".csv"}
             and p != Path(__file__).resolve()]
    paths += [PROJECT / f for f in FILES]
    found = []
    for path in paths:
        text = path.read_text(errors="ignore")
        found += [(f"{path.relative_to(PROJECT)}:{text.count(chr(10), 0, m.start()) + 1}",
                   m.group(1)) for m in POINTER.finditer(text)]
    return found


def test_every_pointer_into_the_readme_names_one_of_its_headings():
    known = headings()
    assert "Quick start" in known  # the scan reads the README's headings
    assert [f"{where}: {name}" for where, name in pointers()
            if name not in known] == []


def test_a_pointer_to_a_moved_section_is_caught():
    assert POINTER.search('(pyproject: peers; README "Set-up")').group(1) == "Set-up"
    assert "Set-up" not in headings()  # moved to docs/setup.md
