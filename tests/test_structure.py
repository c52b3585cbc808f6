"""The layout itself: no import cycle, small modules, a method table without JAX."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "stabjax"
#: "no module over about 400 lines" (issue "One room per concept")
MAX_LINES = 420


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts}


def _import_graph() -> dict:
    """Module -> the stabjax modules it imports anywhere in its body (function-level imports too).

    Importing ``stabjax.p.m`` from outside package ``stabjax.p`` first runs ``stabjax/p/__init__``,
    so that counts as an edge to ``stabjax.p`` as well.
    """
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            found = []
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                found = [
                    f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else source for alias in node.names
                ]
            for target in found:
                if target in modules:
                    targets.add(target)
                    parts = target.split(".")
                    for depth in range(2, len(parts)):  # enclosing subpackages (not the root)
                        enclosing = ".".join(parts[:depth])
                        if not (name == enclosing or name.startswith(enclosing + ".")):
                            targets.add(enclosing)
        targets.discard(name)
        graph[name] = targets
    return graph


def _cycle(graph):
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_import_graph_is_read():
    graph = _import_graph()
    # a few known edges, so that an empty graph cannot pass the cycle test
    assert "stabjax.simulation.plan" in graph["stabjax.simulation.driver"]
    assert "stabjax.laws.registry" in graph["stabjax.laws.base"]
    assert "stabjax.integrators" in graph["stabjax.simulation.batch"]  # the package's __init__ runs first
    assert len(graph) > 40


def test_no_import_cycle_function_level_imports_included():
    assert _cycle(_import_graph()) is None, " -> ".join(_cycle(_import_graph()))


def test_a_cycle_is_detected():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("name", sorted(_modules()))
def test_modules_are_small(name):
    lines = len(_modules()[name].read_text().splitlines())
    assert lines <= MAX_LINES, f"{name}: {lines} lines"


def test_method_table_needs_no_jax():
    """The name table loads with JAX unimportable (a spec checker or a help text need not start JAX)."""
    # empty parent packages: only the table's module and what it imports run
    code = (
        "import sys, types\n"
        "sys.modules['jax'] = None\n"
        f"packages = (('stabjax', {str(PACKAGE)!r}), ('stabjax.integrators', {str(PACKAGE / 'integrators')!r}))\n"
        "for name, path in packages:\n"
        "    sys.modules[name] = types.ModuleType(name); sys.modules[name].__path__ = [path]\n"
        "import stabjax.integrators.registry as module\n"
        "print(','.join(module.METHOD_NAMES))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "euler,heun,rk4,semi_implicit_euler,reference"


def test_no_private_jax_import():
    offenders = [name for name, path in _modules().items() if "jax._src" in path.read_text()]
    assert offenders == []
