"""No import cycles among the facesketch runtime modules and the Blender glue (issue 11).

Static: every ``import`` in a module counts, also those inside functions (a lazy import hides a
cycle from the interpreter, not from a reader). The glue (addon/extension) is read as the
package ``extension``; its ``facesketch.*`` imports point into the runtime graph.
"""

import ast
from pathlib import Path

from conftest import REPO

ROOTS = {"facesketch": REPO / "addon" / "facesketch", "extension": REPO / "addon" / "extension"}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg, root in ROOTS.items():
        for p in sorted(root.rglob("*.py")):
            rel = p.relative_to(root).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The known modules ``name`` imports (absolute and relative, at any depth)."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            # the deepest known module the name refers to (a from-import may name a function)
            while t and t not in known:
                t = t.rpartition(".")[0]
            # importing a package's submodule runs the package's __init__, which is not a
            # dependency worth a cycle report: only edges between modules count
            if t and t != name and t not in ("facesketch", "extension"):
                found.add(t)
    return found


def _graph():
    mods = _modules()
    return {n: _imports(n, p, set(mods)) for n, p in mods.items()}


def _cycle(graph) -> list[str] | None:
    """One import cycle (a list of modules, first == last), or None (depth-first search)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                c = visit(m)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def test_no_import_cycles():
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_check_sees_a_cycle_and_lazy_imports():
    """The checker itself: a two-module cycle through a function-level import is found, and the
    graph holds the glue's known edges (so an empty graph cannot pass)."""
    g = _graph()
    assert "extension.scene" in g["extension.operators"]
    assert "facesketch.core.options" in g["facesketch.core.reconstruct"]
    assert _cycle({"a": {"b"}, "b": {"a"}}) == ["a", "b", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


#: Runtime modules that may import model building or evaluation, each with the reason. The
#: command line is the one entry of ``tools/facesketch``: its build-model, package-wheels /
#: package-addon, evaluate and bench commands run those packages (inside the command functions;
#: in the extension they are never reached: the add-on does not run the CLI).
MAY_IMPORT_BUILD_TIME = {
    "facesketch.core.cli": "the build-model, package-*, evaluate and bench commands",
}
BUILD_TIME = ("facesketch.building", "facesketch.evaluation")


def _runtime_imports_of_build_time(graph) -> dict[str, list[str]]:
    """Shipped module -> the build-time modules it imports (at any depth, also lazily)."""
    out = {}
    for n, deps in graph.items():
        shipped = n == "facesketch.api" or n.startswith(("facesketch.core", "extension"))
        bad = sorted(d for d in deps if d == BUILD_TIME[0] or d == BUILD_TIME[1]
                     or d.startswith(tuple(b + "." for b in BUILD_TIME)))
        if shipped and bad:
            out[n] = bad
    return out


def test_runtime_imports_no_building_or_evaluation():
    """What ships in the extension (facesketch.core, facesketch.api and the glue) never
    imports facesketch.building or facesketch.evaluation, not even inside a function (they are
    not in the zip, so such a call would fail there), except the listed modules."""
    found = _runtime_imports_of_build_time(_graph())
    unexpected = {n: d for n, d in found.items() if n not in MAY_IMPORT_BUILD_TIME}
    assert not unexpected, f"runtime modules import build-time packages: {unexpected}"
    # every listed exception still needs its entry (a stale one would hide a new import)
    assert set(MAY_IMPORT_BUILD_TIME) <= set(found), set(MAY_IMPORT_BUILD_TIME) - set(found)


def test_the_build_time_check_sees_lazy_imports(tmp_path):
    """The checker itself: function-level ``from ..building import x`` / ``from ..evaluation.y
    import z`` in a core module are edges it reports, and the moved build-time modules are in
    the graph (so an empty graph cannot pass)."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from ..building import ict\n"
                     "    from ..evaluation.bench import run\n", encoding="utf-8")
    name = "facesketch.core.probe"
    deps = _imports(name, probe, set(_modules()) | {name})
    assert _runtime_imports_of_build_time({name: deps}) == {
        name: ["facesketch.building", "facesketch.building.ict", "facesketch.evaluation.bench"]}
    g = _graph()
    assert "facesketch.building.head_assets" in g["facesketch.building.bundle_writer"]
    assert "facesketch.building.expression_table" in g["facesketch.building.bundle_writer"]
    assert "facesketch.building.package" in g["facesketch.core.cli"]
