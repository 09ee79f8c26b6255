"""The import structure, read from the source with ``ast`` (nothing is imported, so the test is
fast and finds imports that never run in the suite).

- No import cycle at any level: between the top packages, between sub-packages at every depth
  (``sessions.analysis`` vs ``sessions.session``, ``sessions.analysis.reports`` vs
  ``sessions.analysis.evaluation``...) and between modules.
- No import inside a function that dodges a cycle: a function-level import counts as an edge like
  a module-level one, so one that would close a circle if it were at the top of the file fails
  (heavy libraries imported inside ``run`` stay fine: they form no circle).
- No function-level import of a project module its importer loads anyway (at module level,
  itself or through its imports): a function-level import is there to defer a heavy one.
- No subcommand module (``sessions/commands/<name>.py``, discovered by ``sessions.cli``) imports
  another; their shared helpers live in ``sessions/commands/_*.py`` or outside commands.
- The packages' directions: perception imports none of the others, face_renderer and recorder only
  perception, sessions any of them; nothing imports sessions.
- Inside sessions, the layers import downwards only (``SESSIONS_LAYERS``): yarp <- sources <- session
  <- analysis <- commands <- cli; so nothing outside analysis and commands imports analysis, and
  nothing but cli imports commands (function-level imports count).

Imports under ``if TYPE_CHECKING:`` never run: they count for the directions, not for cycles.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("perception", "face_renderer", "recorder", "sessions")
#: package -> the packages it may import (besides itself)
ALLOWED = {
    "perception": set(),
    "face_renderer": {"perception"},
    "recorder": {"perception"},
    "sessions": {"perception", "face_renderer", "recorder"},
}
COMMANDS = "sessions.commands"
#: sessions' sub-packages and modules from the bottom up: each may import only those before it
SESSIONS_LAYERS = (
    "sessions.yarp",
    "sessions.sources",
    "sessions.session",
    "sessions.analysis",
    "sessions.commands",
    "sessions.cli",
    "sessions.__main__",
)


@dataclass(frozen=True)
class Import:
    source: str  # importing module (dotted)
    target: str  # imported project module (dotted; a package means its __init__)
    line: int
    in_function: bool
    type_only: bool

    def where(self) -> str:
        kind = "function-level " if self.in_function else ""
        return f"{self.source}:{self.line} {kind}import {self.target}"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@lru_cache(maxsize=1)
def project_modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            mods[_module_name(path)] = path
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _resolve(module: str, is_package: bool, node: ast.ImportFrom | ast.Import) -> list[str]:
    """The project modules an import statement loads (the named module, or for ``from X import
    name`` the submodule ``X.name`` when there is one), without the importer's own ancestors."""
    mods = project_modules()
    found: list[str] = []
    if isinstance(node, ast.Import):
        bases = [(alias.name, []) for alias in node.names]
    else:
        if node.level:
            here = module.split(".") if is_package else module.split(".")[:-1]
            here = here[: len(here) - (node.level - 1)]
            base = ".".join(here + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        bases = [(base, [alias.name for alias in node.names])]
    for base, names in bases:
        if base.split(".")[0] not in PACKAGES:
            continue
        subs = [f"{base}.{n}" for n in names if f"{base}.{n}" in mods]
        targets = subs if subs and len(subs) == len(names) else [base, *subs]
        for target in targets:
            # importing a.b.c runs a/__init__ and a/b/__init__ too: the ancestors count unless they
            # are the importer's own (already imported before it)
            parts = target.split(".")
            for i in range(1, len(parts) + 1):
                t = ".".join(parts[:i])
                if t in mods and t != module and not module.startswith(t + "."):
                    found.append(t)
    return list(dict.fromkeys(found))


class _Visitor(ast.NodeVisitor):
    def __init__(self, module: str, is_package: bool):
        self.module, self.is_package = module, is_package
        self.imports: list[Import] = []
        self._function = 0
        self._type_only = 0

    def _add(self, node):
        for target in _resolve(self.module, self.is_package, node):
            self.imports.append(Import(self.module, target, node.lineno, self._function > 0, self._type_only > 0))

    visit_Import = visit_ImportFrom = _add

    def _visit_function(self, node):
        self._function += 1
        self.generic_visit(node)
        self._function -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _visit_function

    def visit_If(self, node: ast.If):
        if _is_type_checking(node.test):
            self._type_only += 1
            for child in node.body:
                self.visit(child)
            self._type_only -= 1
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)


@lru_cache(maxsize=1)
def all_imports() -> tuple[Import, ...]:
    out: list[Import] = []
    for name, path in project_modules().items():
        v = _Visitor(name, path.name == "__init__.py")
        v.visit(ast.parse(path.read_text(), filename=str(path)))
        out.extend(v.imports)
    return tuple(out)


def _at_depth(module: str, depth: int) -> str:
    return ".".join(module.split(".")[:depth])


def _cycles(edges: dict[tuple[str, str], list[Import]]) -> list[list[str]]:
    """The strongly connected components with more than one node (Tarjan), each sorted."""
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[list[str]] = []
    counter = 0

    def strong(v: str):  # recursion depth is bounded by the module count (a few hundred)
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return comps


def _edges(depth: int | None, *, function_level: bool) -> dict[tuple[str, str], list[Import]]:
    edges: dict[tuple[str, str], list[Import]] = {}
    for imp in all_imports():
        if imp.type_only or (imp.in_function and not function_level):
            continue
        a, b = (
            (imp.source, imp.target) if depth is None else (_at_depth(imp.source, depth), _at_depth(imp.target, depth))
        )
        # an edge into one's own ancestor package (sessions.analysis.x -> sessions.analysis at
        # depth 2) is the same node at that depth, not a dependency between two
        if a != b:
            edges.setdefault((a, b), []).append(imp)
    return edges


def _describe(comp: list[str], edges: dict[tuple[str, str], list[Import]]) -> str:
    members = set(comp)
    lines = [f"cycle among {', '.join(comp)}:"]
    for (a, b), imps in sorted(edges.items()):
        if a in members and b in members:
            lines += [f"    {i.where()}" for i in imps[:3]]
            if len(imps) > 3:
                lines.append(f"    ... and {len(imps) - 3} more {a} -> {b}")
    return "\n".join(lines)


def _max_depth() -> int:
    return max(len(m.split(".")) for m in project_modules())


def test_the_imports_are_read():
    """The reader sees the project: every package, and imports in both forms."""
    mods = project_modules()
    assert {m.split(".")[0] for m in mods} == set(PACKAGES)
    targets = {i.target for i in all_imports()}
    assert "perception.events" in targets and "recorder" in {t.split(".")[0] for t in targets}
    assert any(i.in_function for i in all_imports())


@pytest.mark.parametrize("depth", range(1, _max_depth()))
def test_no_import_cycle_between_packages(depth):
    """No cycle between the packages seen ``depth`` dots deep (1: perception, recorder...; 2:
    sessions.analysis, sessions.commands, sessions.runner...); function-level imports count."""
    edges = _edges(depth, function_level=True)
    comps = _cycles(edges)
    assert not comps, "\n".join(_describe(c, edges) for c in comps)


def test_no_import_cycle_between_modules():
    edges = _edges(None, function_level=False)
    comps = _cycles(edges)
    assert not comps, "\n".join(_describe(c, edges) for c in comps)


def test_no_function_level_import_dodges_a_cycle():
    """A function-level import that would close a circle at module level (its target reaches the
    importer through other imports) is a circle hidden from Python, not removed."""
    edges = _edges(None, function_level=True)
    graph: dict[str, set[str]] = {}
    for a, b in edges:
        graph.setdefault(a, set()).add(b)

    def reaches(start: str, goal: str) -> bool:
        seen, todo = {start}, [start]
        while todo:
            v = todo.pop()
            if v == goal:
                return True
            for w in graph.get(v, ()):
                if w not in seen:
                    seen.add(w)
                    todo.append(w)
        return False

    dodges = [i.where() for i in all_imports() if i.in_function and not i.type_only and reaches(i.target, i.source)]
    assert not dodges, "function-level imports closing a circle:\n" + "\n".join(dodges)


def _loaded_at_import(module: str, graph: dict[str, set[str]]) -> set[str]:
    """The project modules importing ``module`` loads (its module-level imports, transitively)."""
    seen, todo = set(), [module]
    while todo:
        for w in graph.get(todo.pop(), ()):
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def _defines_getattr(path: Path) -> bool:
    """A module whose names are loaded when first used (a module-level ``__getattr__``, PEP 562)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return any(isinstance(n, ast.FunctionDef) and n.name == "__getattr__" for n in tree.body)


def test_no_function_level_import_of_a_module_already_loaded():
    """A function-level import of a project module defers a heavy import (Rerun, MCAP, pandas,
    optuna, Dask...) until it is needed; one of a module that its importer already loads at module
    level (itself or through its imports) defers nothing and belongs at the top of the file."""
    graph: dict[str, set[str]] = {}
    for a, b in _edges(None, function_level=False):
        graph.setdefault(a, set()).add(b)
    lazy = {m for m, path in project_modules().items() if _defines_getattr(path)}  # recorder: SessionReader...
    statements: dict[tuple[str, int], list[Import]] = {}  # a statement loads its module and its packages
    for imp in all_imports():
        if imp.in_function and not imp.type_only and imp.target not in lazy:
            statements.setdefault((imp.source, imp.line), []).append(imp)
    loaded: dict[str, set[str]] = {}
    bad = []
    for (source, _), imps in sorted(statements.items()):
        if source not in loaded:
            loaded[source] = _loaded_at_import(source, graph)
        if all(i.target in loaded[source] for i in imps):
            bad.append(imps[-1].where())
    assert not bad, "function-level imports of modules their importer loads anyway:\n" + "\n".join(bad)


def test_no_command_imports_another():
    commands = {
        m for m in project_modules() if m.startswith(COMMANDS + ".") and not m.rsplit(".", 1)[1].startswith("_")
    }
    assert commands, "no subcommand modules found"
    bad = [i.where() for i in all_imports() if i.source in commands and i.target in commands]
    assert not bad, "subcommands importing another subcommand:\n" + "\n".join(bad)


def test_packages_import_in_their_direction():
    bad = []
    for imp in all_imports():
        a, b = imp.source.split(".")[0], imp.target.split(".")[0]
        if a != b and b not in ALLOWED[a]:
            bad.append(f"{imp.where()} ({a} may import only {sorted(ALLOWED[a]) or 'none of the others'})")
    assert not bad, "\n".join(bad)


def test_sessions_layers_import_downwards():
    """``sessions/__init__.py``, ``sessions/analysis/__init__.py`` and ``sessions/session/__init__.py``
    state the directions: the session never imports analysis or commands, only commands (and
    analysis itself) import analysis, only cli imports commands."""

    def layer(module: str) -> int | None:
        for k, name in enumerate(SESSIONS_LAYERS):
            if module == name or module.startswith(name + "."):
                return k
        return None

    assert {layer(m) for m in project_modules() if m.startswith("sessions.")} == set(range(len(SESSIONS_LAYERS)))
    bad = []
    for imp in all_imports():
        a, b = layer(imp.source), layer(imp.target)
        if a is not None and b is not None and b > a:
            bad.append(
                f"{imp.where()} ({SESSIONS_LAYERS[a]} may import only {', '.join(SESSIONS_LAYERS[:a]) or 'none'})"
            )
    assert not bad, "imports running up the sessions layers:\n" + "\n".join(bad)


def test_cycle_finder_finds_a_cycle():
    """The checks above are only as good as the cycle finder: it finds a planted circle."""

    def imp(a, b):
        return Import(a, b, 1, False, False)

    edges = {
        ("a", "b"): [imp("a", "b")],
        ("b", "c"): [imp("b", "c")],
        ("c", "a"): [imp("c", "a")],
        ("c", "d"): [imp("c", "d")],
    }
    assert _cycles(edges) == [["a", "b", "c"]]
    assert _cycles({("a", "b"): [imp("a", "b")]}) == []


def _named_imports(path: Path, module: str | None) -> list[tuple[int, str, str | None]]:
    """Every project import in a file, module- or function-level: (line, module, name or None)."""
    out: list[tuple[int, str, str | None]] = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names if a.name.split(".")[0] in PACKAGES]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if module is None:
                    continue
                here = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
                here = here[: len(here) - (node.level - 1)]
                base = ".".join(here + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] in PACKAGES:
                out += [(node.lineno, base, a.name) for a in node.names]
    return out


def test_every_project_import_resolves():
    """An import inside a function runs only when that function does: a module renamed by a
    restructure and missed there fails late, on a user's machine. Every project import in the
    packages, benchmarks/ and scripts/ must name a module (and a name in it) that exists."""
    import importlib

    files = [(path, name) for name, path in project_modules().items()]
    files += [(p, None) for d in ("benchmarks", "scripts") for p in sorted((ROOT / d).rglob("*.py"))]
    broken = []
    for path, module in files:
        for line, base, name in _named_imports(path, module):
            where = f"{path.relative_to(ROOT)}:{line}"
            try:
                mod = importlib.import_module(base)
            except ImportError as e:
                broken.append(f"{where} {base}: {e}")
                continue
            if name is not None and name != "*" and not hasattr(mod, name):
                try:
                    importlib.import_module(f"{base}.{name}")
                except ImportError:
                    broken.append(f"{where} {base} has no {name}")
    assert not broken, "imports that do not resolve:\n" + "\n".join(broken)
