"""The layering of DESIGN.md §2, checked on the import statements of the source.

Every import that runs (module level or inside a function; not those under
``if TYPE_CHECKING:``) is an edge of the module graph.  The graph must respect the layers
(``ioc_envs`` < ``methods`` < ``baselines`` < ``eval``, ``ioc_envs.core`` below
``ioc_envs.envs``) and have no cycle inside a package.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("ioc_envs", "methods", "baselines", "eval")


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runtime_imports(tree: ast.AST) -> list[tuple[str, tuple[str, ...]]]:
    """(module, imported names) of every import outside ``if TYPE_CHECKING:`` blocks."""
    out = []

    def visit(node):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.extend((alias.name, ()) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module, tuple(alias.name for alias in node.names)))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return out


def _graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (``from pkg import submodule`` counts as the submodule)."""
    files = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph = {}
    for name, path in files.items():
        edges = set()
        for module, names in _runtime_imports(ast.parse(path.read_text())):
            if module.split(".")[0] not in PACKAGES:
                continue
            subs = [f"{module}.{n}" for n in names if f"{module}.{n}" in files]
            edges.update(subs or [module])
        graph[name] = edges - {name}
    return graph


GRAPH = _graph()


def _layer(module: str) -> int:
    return PACKAGES.index(module.split(".")[0])


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_only_lower_layers(module):
    # methods and baselines may both import methods' interface; eval imports everything
    allowed = {"ioc_envs": {"ioc_envs"}, "methods": {"ioc_envs", "methods"},
               "baselines": {"ioc_envs", "methods", "baselines"}, "eval": set(PACKAGES)}[module.split(".")[0]]
    wrong = sorted(m for m in GRAPH[module] if m.split(".")[0] not in allowed)
    assert not wrong, f"{module} imports {wrong} (DESIGN.md §2)"


#: what eval may use of methods: the estimator interface and the registry, never a method module
METHODS_INTERFACE = {"methods", "methods.base", "methods.registry"}


@pytest.mark.parametrize("module", sorted(m for m in GRAPH if m.split(".")[0] == "eval"))
def test_eval_uses_only_the_estimator_interface(module):
    wrong = sorted(m for m in GRAPH[module] if m.split(".")[0] in ("methods", "baselines") and m not in METHODS_INTERFACE)
    assert not wrong, f"{module} imports {wrong}: eval scores every estimator through its FittedResult"


def test_core_imports_no_env():
    wrong = {m: sorted(e for e in edges if e.startswith("ioc_envs.envs"))
             for m, edges in GRAPH.items() if m.startswith("ioc_envs.core")}
    assert not {m: e for m, e in wrong.items() if e}, "the problem spec and solvers must not import the envs"


def _cycle(nodes: set[str]) -> list[str] | None:
    """One import cycle among ``nodes`` (package ``__init__`` re-exports excluded), or None."""
    state, stack = {}, []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for m in sorted(GRAPH[n] & nodes):
            if state.get(m) == "open":
                return stack[stack.index(m):] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = "done"
        return None

    for n in sorted(nodes):
        if n not in state and (found := visit(n)):
            return found
    return None


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycle(package):
    modules = {m for m in GRAPH if m.split(".")[0] == package and m not in PACKAGES
               and not m.endswith(".__init__")}
    assert _cycle(modules) is None, f"import cycle: {' -> '.join(_cycle(modules))}"


def test_the_check_sees_cycles_and_layers():
    """The graph is read from the source: known edges are in it."""
    assert "ioc_envs.core.problem" in GRAPH["ioc_envs.core.ocp"] or "ioc_envs.core.ocp" in GRAPH["ioc_envs.core.problem"]
    assert "ioc_envs.core.shooting" in GRAPH["ioc_envs.core.ocp"]
    assert "methods.base" in GRAPH["methods.kkt_relaxed"]
