"""The package's shape, read from its source with :mod:`ast` (no import, no GL): no import
circle between grader's modules, no function over 80 lines, no module over 600.

Every import counts: at the top, inside a function (a late import hides a circle, it does not
remove it) and under ``if TYPE_CHECKING:`` (a type-only circle is still one a reader has to
follow). ``from grader.x import y`` is an edge to the module ``grader.x.y`` when there is one,
else to ``grader.x``; importing a module is not counted as importing its parent packages.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "grader"
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 600


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


def _target(name: str, modules: dict[str, Path]) -> str | None:
    """The module of grader's that importing ``name`` reads (the nearest existing prefix)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, dict[str, int]]:
    """``{module: {imported module: line of the first such import}}`` over grader's modules
    (parsed once per run: the tree does not change under the tests; each caller gets a copy)."""
    return {name: dict(edges) for name, edges in _parsed_graph().items()}


@functools.cache
def _parsed_graph() -> dict[str, dict[str, int]]:
    modules = _modules()
    graph: dict[str, dict[str, int]] = {}
    for name, path in modules.items():
        edges = graph.setdefault(name, {})
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str | None] = []
            if isinstance(node, ast.Import):
                targets = [_target(alias.name, modules) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                if source.split(".")[0] != "grader":
                    continue
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in modules else _target(source, modules)
                           for a in node.names]
            for target in targets:
                if target and target != name:
                    edges.setdefault(target, node.lineno)
    return graph


def find_cycle(graph: dict[str, dict[str, int]]) -> list[str] | None:
    """One import circle as ``[a, b, ..., a]``, or None (depth-first search, in sorted order)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, {})):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def test_the_graph_sees_every_kind_of_import():
    """The edges the cycle check relies on: a late import, a TYPE_CHECKING one, a relative one."""
    graph = import_graph()
    assert "grader.sandbox" in graph["grader"]  # inside grade(): a function-local import
    assert "grader.engine.assignment" in graph["grader.instructor.lms.base"]  # under TYPE_CHECKING
    assert "grader.engine.similarity" in graph["grader.engine.metrics"]
    assert find_cycle({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b": 1}, "b": {}}) is None


def test_no_import_circle():
    graph = import_graph()
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(
        f"{a} (line {graph[a][b]})" for a, b in zip(cycle, cycle[1:])) + f" -> {cycle[-1]}"


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def test_no_function_over_80_lines():
    """Lines from the ``def`` (decorators left out) to the function's last line, docstring included."""
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for fn in _functions(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            n = fn.end_lineno - fn.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append(f"{rel}:{fn.lineno} {fn.name} ({n} lines)")
    assert not long, "functions over 80 lines: " + "; ".join(long)


def test_no_module_over_600_lines():
    long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_MODULE_LINES:
            long.append(f"{rel} ({n} lines)")
    assert not long, "modules over 600 lines: " + "; ".join(long)



# The floors, lowest first: a module imports only from its own room or a lower floor. instructor
# and lab stand side by side on one floor (neither imports the other); the package's own
# ``grader`` (grade, grade_many) is a face over the sandbox, in its room.
FLOORS: list[tuple[str, ...]] = [
    ("grader.errors", "grader.version", "grader.fileio", "grader.i18n"),
    ("grader.engine",),
    ("grader.settings",),
    ("grader.sandbox",),
    ("grader.db",),
    ("grader.course",),
    ("grader.instructor", "grader.lab"),
    ("grader.service",),
    ("grader.cli",),
]

FACES = {"grader": "grader.sandbox"}


def room_of(module: str) -> tuple[int, str]:
    """(floor, room) of a module of grader's: the longest room name it is or lies in."""
    module = FACES.get(module, module)
    best: tuple[int, str] | None = None
    for floor, rooms in enumerate(FLOORS):
        for room in rooms:
            if (module == room or module.startswith(room + ".")) and (best is None or len(room) > len(best[1])):
                best = (floor, room)
    assert best is not None, f"{module} is on no floor of the layer rule"
    return best


def layer_violations(graph: dict[str, dict[str, int]], modules: dict[str, Path]) -> list[str]:
    """Every import up a floor or sideways into another room, as ``path:line a imports b (why)``."""
    found = []
    for name in sorted(graph):
        floor, room = room_of(name)
        for target, line in sorted(graph[name].items()):
            t_floor, t_room = room_of(target)
            if t_room != room and t_floor >= floor:
                rel = modules[name].relative_to(ROOT).as_posix()
                way = "up a floor" if t_floor > floor else "sideways"
                found.append(f"{rel}:{line} {name} imports {target} ({way}: {room} -> {t_room})")
    return found


def test_the_layer_rule_names_the_offending_import():
    modules = {"grader.course.x": ROOT / "grader/course/x.py", "grader.lab.y": ROOT / "grader/lab/y.py"}
    graph = {"grader.course.x": {"grader.service.store": 12, "grader.db": 3}, "grader.lab.y": {"grader.instructor.run": 4},
             "grader.service.store": {}, "grader.db": {}, "grader.instructor.run": {}}
    assert layer_violations(graph, modules) == [
        "grader/course/x.py:12 grader.course.x imports grader.service.store (up a floor: grader.course -> grader.service)",
        "grader/lab/y.py:4 grader.lab.y imports grader.instructor.run (sideways: grader.lab -> grader.instructor)"]


def test_imports_only_go_down_the_floors():
    """errors/version/fileio/i18n < engine < settings < sandbox < db < course < instructor, lab <
    service < cli (docs: /work/shared/ARCHITECTURE.md's contracts)."""
    found = layer_violations(import_graph(), _modules())
    assert not found, "imports against the layer rule:\n" + "\n".join(found)


def test_the_store_composes_its_parts():
    """The store is four parts over one database, composed, not mixed into one class: no part
    inherits another's tables, the LTI part is given the course's, and each public name is one
    part's (so the store's flat name for it is never ambiguous)."""
    import tempfile

    from grader.course.store import CourseStore
    from grader.db import Database, Part
    from grader.service.accounts import AccountStore
    from grader.service.lti.store import LtiStore
    from grader.service.store import _OWNER, Store
    from grader.service.submissions import SubmissionStore

    parts = (AccountStore, SubmissionStore, CourseStore, LtiStore)
    assert Store.__mro__ == (Store, object)
    assert all(p.__bases__ == (Part,) for p in parts)
    with tempfile.TemporaryDirectory() as tmp:
        store = Store(tmp)
        try:
            assert isinstance(store.db, Database)
            assert {type(getattr(store, a)) for a in ("accounts", "submissions", "course", "lti")} == set(parts)
            assert all(getattr(store, a).database is store.db for a in ("accounts", "submissions", "course", "lti"))
            assert store.lti.course is store.course
            # a flat name is the owning part's own bound method; the clock is the database's
            assert store.grant_extension.__self__ is store.course and store.upsert_user.__self__ is store.accounts
            assert _OWNER["lti_links"] == "lti" and _OWNER["finish"] == "submissions"
            clock = type("C", (), {"now": lambda self: None})()
            store.clock = clock
            assert store.course.clock is clock and store.db.clock is clock
            with pytest.raises(AttributeError):
                store.no_such_method  # noqa: B018
        finally:
            store.close()
