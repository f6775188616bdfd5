"""No import cycle in core/, server/ or storage/: every `import` and `from ... import` of a module of
these packages, at module level and inside functions alike (a lazy import that closes a cycle still
ties the two modules together), read with `ast`; `if TYPE_CHECKING:` blocks are left out (never run)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("core", "server", "storage")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The known modules `name` imports. `from pkg import sub` counts `pkg.sub` when it is a module, else
    `pkg` (a name defined in pkg/__init__.py). Importing a.b.c runs a and a.b first: their edges count too."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    out: set[str] = set()

    def add(target: str) -> None:
        parts = target.split(".")
        for i in range(1, len(parts) + 1):
            m = ".".join(parts[:i])
            if m in known and m != name and not name.startswith(m + "."):  # a package's own parents run first
                out.add(m)

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _type_checking(child):
                for n in child.orelse:
                    visit(n)
                continue
            if isinstance(child, ast.Import):
                for a in child.names:
                    add(a.name)
            elif isinstance(child, ast.ImportFrom):
                base = here[: len(here) - child.level + 1] if child.level else []
                mod = ".".join([*base, *(child.module.split(".") if child.module else [])])
                for a in child.names:
                    sub = f"{mod}.{a.name}" if mod else a.name
                    add(sub if sub in known else mod)
            visit(child)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {m: imports_of(m, p, known) for m, p in mods.items()}


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One cycle as [a, b, ..., a], or None (iterative DFS, white/grey/black)."""
    state: dict[str, int] = {}
    for start in sorted(g):
        if state.get(start):
            continue
        stack = [(start, iter(sorted(g[start])))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
                continue
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(g.get(nxt, ())))))
                path.append(nxt)
    return None


def test_the_reader_sees_imports_and_cycles(tmp_path):
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(g) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    full = graph()
    assert "storage.migrations" in full["storage.db"]  # module level
    assert "storage.errors" in full["storage.migrations"]
    assert "core.learner" in full["core.evaluation"]  # a lazy import inside a function counts
    assert strongly_connected({"a": {"b"}, "b": {"a", "c"}, "c": set()}) == [{"a", "b"}]


# Cycles known and owned elsewhere, each to be broken by its owner; an entry whose cycle is gone fails
# the test below, so the list only shrinks.
KNOWN: list[set[str]] = []


def strongly_connected(g: dict[str, set[str]]) -> list[set[str]]:
    """The modules that import each other, directly or not (components of more than one module)."""
    cycles, seen = [], set()
    for m in sorted(g):
        if m in seen:
            continue
        reach = _reach(g, m)
        comp = {x for x in reach if m in _reach(g, x)}
        if len(comp) > 1:
            cycles.append(comp)
        seen |= comp
    return cycles


def _reach(g, start) -> set[str]:
    out, todo = set(), [start]
    while todo:
        for n in g.get(todo.pop(), ()):
            if n not in out:
                out.add(n)
                todo.append(n)
    return out


def test_no_import_cycle_in_core_server_storage():
    g = graph()
    found = strongly_connected(g)
    new = [c for c in found if c not in KNOWN]
    if new:
        # the same modules, as one concrete cycle to read
        cycle = find_cycle({m: g[m] & new[0] for m in new[0]})
        raise AssertionError("import cycle: " + " -> ".join(cycle))
    gone = [c for c in KNOWN if c not in found]
    assert not gone, f"no longer a cycle, take it off KNOWN: {gone}"
