"""The package layout keeps its rules (docs/architecture.md): imports go one way between the
layers, module-level imports have no cycle, modules and functions stay small."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "uqspline"

#: Layer of each top-level part; a module may import only from its own layer or lower ones
#: (studies and report both sit above uq; report never imports studies).
LAYERS = {
    "util": 0, "physics": 1, "rig": 1, "paper_data": 1, "forward": 2, "uq": 3, "report": 4, "studies": 5, "cli": 6,
}
FORBIDDEN = {("report", "studies")}
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(path: Path, name: str, *, top_level_only: bool = False) -> set[str]:
    """The uqspline modules that ``path`` imports (anywhere in it, or at module level only)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            if module.startswith("uqspline"):
                found.add(module)
                found.update(f"{module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.startswith("uqspline"))
    return found


def _part(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_imports_go_one_way_between_layers():
    wrong = []
    for name, path in _modules().items():
        mine = _part(name)
        if mine is None:
            continue
        for target in _imports(path, name):
            theirs = _part(target)
            if theirs is None or theirs not in LAYERS or theirs == mine:
                continue
            if LAYERS[theirs] > LAYERS[mine] or (mine, theirs) in FORBIDDEN:
                wrong.append(f"{name} imports {target}")
    assert not wrong, "imports against the layering of docs/architecture.md:\n" + "\n".join(sorted(set(wrong)))


def test_module_level_imports_have_no_cycle():
    modules = _modules()
    graph = {name: {t for t in _imports(path, name, top_level_only=True) if t in modules and t != name}
             for name, path in modules.items()}
    # A package's __init__ importing its own submodules is not a cycle of concepts.
    for name in graph:
        graph[name] = {t for t in graph[name] if not t.startswith(name + ".")}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_modules_stay_small():
    big = {name: n for name, path in _modules().items() if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not big, f"modules above {MAX_MODULE_LINES} lines: {big}"


def test_functions_stay_short():
    long = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append(f"{name}.{node.name} ({length} lines)")
    assert not long, f"functions above {MAX_FUNCTION_LINES} lines: {long}"


@pytest.mark.parametrize("word", ["issue 1", "issue 2", "issue 3", "issue 4", "issue 5", "issue 6", "issue 7",
                                  "until the registry", "stand-in"])
def test_no_issue_numbers_or_leftovers_in_code(word):
    hits = [f"{name}" for name, path in _modules().items() if word in path.read_text().lower()]
    assert not hits, f"{word!r} in {hits}"


def test_the_store_context_hashes_every_physics_module_the_forward_function_imports():
    """An edit of any module ``uqspline.forward`` runs must change the store context (no stale
    rows reused): every ``uqspline.physics`` module it imports is in ``MODEL_MODULES``."""
    import subprocess
    import sys

    code = ("import sys, uqspline.forward; from uqspline.studies.runner import MODEL_MODULES; "
            "print(' '.join(m for m in sorted(sys.modules) if m.startswith('uqspline.physics.') "
            "and m not in MODEL_MODULES))")
    missing = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert missing == [], missing
