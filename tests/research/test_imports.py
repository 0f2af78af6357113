"""The package's import graph: research tooling on top of the env package, no cycles."""

import ast
import importlib
import re
import subprocess
import sys
from pathlib import Path

import soildoze

PACKAGE = Path(soildoze.__file__).resolve().parent


def _imports() -> dict[str, set[str]]:
    """Module name to the soildoze modules it imports (at any depth of its code)."""
    graph: dict[str, set[str]] = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.add(node.module)
                # "from soildoze.research import dataset" imports the submodule.
                found |= {f"{node.module}.{a.name}" for a in node.names}
        graph[name] = {m for m in found if m in _modules()} - {name}
    return graph


def _modules() -> set[str]:
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)
            .removesuffix(".__init__") for p in PACKAGE.rglob("*.py")}


def test_the_env_package_never_imports_the_research_tooling():
    for name, deps in _imports().items():
        if not name.startswith("soildoze.research"):
            assert not {d for d in deps if d.startswith("soildoze.research")}, name


def test_no_module_imports_itself_through_others():
    graph = _imports()
    done: set[str] = set()

    def visit(name: str, path: tuple[str, ...]) -> None:
        assert name not in path, " -> ".join((*path, name))
        if name in done:
            return
        for dep in graph.get(name, ()):
            # A package's __init__ runs before its submodules: importing a parent is fine.
            if not name.startswith(dep + "."):
                visit(dep, (*path, name))
        done.add(name)

    for name in sorted(graph):
        visit(name, ())


def test_import_soildoze_loads_no_research_dependency():
    code = ("import sys, soildoze; print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('pyarrow', 'scipy', 'matplotlib', 'tqdm') or m.startswith('soildoze.research')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"


def test_every_command_readme_gives_is_a_module_with_a_main():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    names = set(re.findall(r"python\s+-m\s+(soildoze[\w.]*\w)", readme)) - {
        "soildoze.research.NAME"}
    assert {"soildoze.research.dataset", "soildoze.research.report"} <= names
    for name in sorted(names):
        assert callable(getattr(importlib.import_module(name), "main", None)), name
