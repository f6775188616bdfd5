"""No import cycle and no broken layer in core/, server/, storage/ or bench/: every `import` and
`from ... import` of a module of these packages, at module level and inside functions alike (a lazy
import that closes a cycle still ties the two modules together), read with `ast`; `if TYPE_CHECKING:`
blocks are left out (never run). The layers are LAYERS below, docs/architecture.md's tree."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("core", "server", "storage", "bench")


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
    assert "core.learning.inputs" in full["core.evaluation.evaluate"]  # a lazy import inside a function counts
    assert "core.model.env" in full["core.model.pettingzoo_env"]  # `from core.model import env`: the module
    assert "bench.suite" in full["bench.runner"]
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


def test_no_import_cycle_in_core_server_storage_bench():
    g = graph()
    found = strongly_connected(g)
    new = [c for c in found if c not in KNOWN]
    if new:
        # the same modules, as one concrete cycle to read
        cycle = find_cycle({m: g[m] & new[0] for m in new[0]})
        raise AssertionError("import cycle: " + " -> ".join(cycle))
    gone = [c for c in KNOWN if c not in found]
    assert not gone, f"no longer a cycle, take it off KNOWN: {gone}"


# Bottom to top: a module may import its own layer and the layers below, never one above. A module belongs
# to the layer of the longest prefix that names it. core and storage are independent: neither imports the
# other (FORBIDDEN), and neither imports server or bench.
LAYERS: list[tuple[str, ...]] = [
    ("core", "core.stats", "core.spec", "storage"),
    ("core.model",),
    ("core.potential",),
    ("core.learning",),
    ("core.evaluation",),
    ("core.experiments",),
    ("core.studies",),
    ("server.settings", "server.versioning", "server.csvout", "server.search_csv", "server.progress",
     "server.report"),  # shared by the api and the cli
    ("server.jobs",),
    ("server.executors",),
    ("server.api",),
    ("server.cli", "bench"),
]
FORBIDDEN = [("core", "storage"), ("core", "server"), ("core", "bench"), ("storage", "core"),
             ("storage", "server"), ("storage", "bench"), ("server", "bench")]


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


# Bare packages whose __init__ imports nothing (tested below): importing any of their modules runs it, from
# any layer.
EMPTY_PACKAGES = ("server",)


def layer_of(module: str) -> int:
    if module in EMPTY_PACKAGES:
        return 0
    best, rank = "", None
    for i, layer in enumerate(LAYERS):
        for prefix in layer:
            if _under(module, prefix) and len(prefix) > len(best):
                best, rank = prefix, i
    if rank is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS")
    return rank


def test_the_empty_packages_import_nothing():
    g = graph()
    assert all(g[p] == set() for p in EMPTY_PACKAGES)


def layer_violations(g: dict[str, set[str]]) -> list[str]:
    out = []
    for m in sorted(g):
        for dep in sorted(g[m]):
            if layer_of(dep) > layer_of(m):
                out.append(f"{m} imports {dep}, a layer above it")
            out += [f"{m} imports {dep}: {a} never imports {b}" for a, b in FORBIDDEN
                    if _under(m, a) and _under(dep, b)]
    return out


def test_the_layer_check_fails_on_a_planted_violation():
    g = graph()
    assert layer_of("core.model.env") < layer_of("core.learning.learner") < layer_of("core.studies.catalog")
    planted = {**g, "core.model.env": g["core.model.env"] | {"core.learning.learner"}}
    assert layer_violations(planted) == ["core.model.env imports core.learning.learner, a layer above it"]
    planted = {**g, "storage.db": g["storage.db"] | {"core.spec.specs"}}
    assert layer_violations(planted) == ["storage.db imports core.spec.specs: storage never imports core"]
    planted = {**g, "core.spec.specs": g["core.spec.specs"] | {"storage.db"}}
    assert layer_violations(planted) == ["core.spec.specs imports storage.db: core never imports storage"]


def test_every_module_keeps_to_its_layer():
    assert layer_violations(graph()) == []


def test_the_folders_stay_small():
    """docs/architecture.md's aims: no folder of core/ (at any depth) beyond 12 modules, no module of core/ over
    400 lines."""
    core = ROOT / "core"
    for pkg in [core, *(d for d in core.rglob("*") if d.is_dir() and (d / "__init__.py").is_file())]:
        mods = [p for p in pkg.glob("*.py") if p.name != "__init__.py"]
        assert len(mods) <= 12, f"{pkg.relative_to(ROOT)} holds {len(mods)} modules: split it"
        for p in mods:
            n = len(p.read_text().splitlines())
            assert n <= 400, f"{p.relative_to(ROOT)} has {n} lines: split it"


def test_the_architecture_page_draws_core_as_it_is_on_disk():
    """docs/architecture.md's core/ tree names every module of every core/ folder, and no module that is not
    there (the folders are the parts: a module moved or added without the page fails here). A folder inside a
    folder (`    algorithms/`) holds the names drawn after it up to the next entry of its parent."""
    import re

    text = (ROOT / "docs" / "architecture.md").read_text()
    block = text[text.index("core/          "):text.index("\nstorage/")]
    drawn: dict[str, set[str]] = {}
    folder = sub = ""
    for line in block.splitlines():
        m = re.match(r"^  (\w+)/ ", line)
        if m:
            folder, sub = m.group(1), ""
        m = re.match(r"^    (\w+)/", line)
        if m:
            sub = m.group(1)
        elif re.match(r"^    \S", line):  # the parent folder's next entry ends its subfolder
            sub = ""
        names = set(re.findall(r"(?<![/\w])(\w+)\.py\b", line))  # not a path (tests/storage/...)
        if names:
            key = (f"{folder}/{sub}" if sub else folder) if line.startswith("    ") else ""
            drawn.setdefault(key, set()).update(names)
    disk: dict[str, set[str]] = {}
    for p in (ROOT / "core").rglob("*.py"):
        if p.name != "__init__.py":
            disk.setdefault(p.parent.relative_to(ROOT / "core").as_posix().replace(".", ""), set()).add(p.stem)
    assert disk and drawn == disk, {k: (sorted(drawn.get(k, set()) - disk.get(k, set())),
                                           sorted(disk.get(k, set()) - drawn.get(k, set())))
                                       for k in set(drawn) | set(disk) if drawn.get(k) != disk.get(k)}
