"""The code stays a house to live in: small modules and functions, imports that point one way, no private
names reached into from outside, each tolerance defined once (planner/ and service/)."""

from __future__ import annotations

import ast
import collections
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("planner", "service")
MAX_MODULE_LINES = 500  # non-blank
MAX_FUNCTION_LINES = 100  # def to its last line, docstring included


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


@functools.cache
def _trees() -> dict:
    """Module name -> its parsed source (parsed once, on first use: collecting the suite stays fast)."""
    return {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


def _imports(name: str) -> list[tuple[str, str | None]]:
    """(module, imported name or None) of every import statement of module ``name``, anywhere in it."""
    package = name.split(".") if MODULES[name].name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(_trees()[name]):
        if isinstance(node, ast.Import):
            out += [(alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                out.append((submodule, None) if submodule in MODULES else (base, alias.name))
    return out


def _owner(module: str) -> str | None:
    """The module of ours that ``module`` names (a package for a name inside it), or None."""
    while module and module not in MODULES:
        module = module.rpartition(".")[0]
    return module or None


def test_the_rules_see_the_whole_code():
    assert len(MODULES) > 80 and {"planner.motion", "service.node.server", "service.cli.main"} <= set(MODULES)


def test_no_module_is_longer_than_a_few_hundred_lines():
    long = {}
    for name, path in MODULES.items():
        lines = sum(1 for line in path.read_text().splitlines() if line.strip())
        if lines > MAX_MODULE_LINES:
            long[name] = lines
    assert not long, f"modules over {MAX_MODULE_LINES} non-blank lines: {long}"


def test_no_function_is_longer_than_a_screenful_or_two():
    long = {}
    for name, tree in _trees().items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long[f"{name}.{node.name}"] = lines
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines: {long}"


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules():
    graph = {name: set() for name in MODULES}
    for name in MODULES:
        for module, _ in _imports(name):
            owner = _owner(module)
            if owner is not None and owner != name:
                graph[name].add(owner)
    assert not _cycles(graph)


def test_service_imports_point_one_way():
    allowed = {
        "service.protocol": {"service.protocol"},
        "service.node": {"service.node", "service.protocol"},
        "service.sim": {"service.sim", "service.protocol"},
    }
    wrong = []
    for name in MODULES:
        if name.startswith("planner"):
            wrong += [(name, m) for m, _ in _imports(name) if m.startswith("service")]
        for part, may in allowed.items():
            if name.startswith(part):
                for module, _ in _imports(name):
                    if module.startswith("service") and not any(module.startswith(p) for p in may):
                        wrong.append((name, module))
    assert not wrong


def test_no_private_name_is_imported_from_outside_its_package():
    wrong = []
    for name in MODULES:
        for module, imported in _imports(name):
            if _owner(module) is None:
                continue
            if imported is not None and imported.startswith("_") and not imported.startswith("__"):
                wrong.append((name, f"{module}.{imported}"))
            parts = module.split(".")
            for i, part in enumerate(parts):
                if part.startswith("_") and not part.startswith("__"):
                    package = ".".join(parts[:i])
                    if name != package and not name.startswith(package + "."):
                        wrong.append((name, module))
                    break
    assert not wrong


@pytest.mark.parametrize("word", ["TOLERANCE", "SLACK"])
def test_each_tolerance_is_defined_once(word):
    where = collections.defaultdict(list)
    for name, tree in _trees().items():
        for node in tree.body:
            targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
            for target in targets:
                if isinstance(target, ast.Name) and word in target.id and target.id.isupper():
                    where[target.id].append(name)
    assert where, f"no {word} constant found"
    assert {k: v for k, v in where.items() if len(v) > 1} == {}
