"""The package's modules import one way: no import cycle anywhere in pinbarrier/ (imports inside
functions count too), and the low layers know nothing of the laws, plants or runs."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "pinbarrier"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    files = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: set[str] = set()
        tree = ast.parse(path.read_text())
        typing_only = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and ast.unparse(block.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")
            for n in ast.walk(block)
        }  # annotations only: not imported at run time
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    target = ".".join([*base, node.module] if node.module else base)
                else:
                    target = node.module or ""
                if not target.startswith("pinbarrier"):
                    continue
                subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in files]
                edges.update(subs or [target])
            elif isinstance(node, ast.Import):
                edges.update(a.name for a in node.names if a.name.startswith("pinbarrier"))
        graph[name] = {e for e in edges if e in files and e != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                return [*stack[stack.index(m) :], m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_no_import_cycle() -> None:
    graph = _graph()
    # a package __init__ imports its own modules; that edge back is how Python packages work
    pruned = {n: {m for m in e if not (n.startswith(m + ".") and m in graph)} for n, e in graph.items()}
    cycle = _cycle(pruned)
    assert cycle is None, " -> ".join(cycle or [])


@pytest.mark.parametrize(
    ("low", "never"),
    [
        ("pinbarrier.kernels", "pinbarrier."),
        ("pinbarrier.transform", "pinbarrier.controllers"),
        ("pinbarrier.robot", "pinbarrier.controllers"),
        ("pinbarrier.controllers.barrier", "pinbarrier.plant"),
        ("pinbarrier.controllers.base", "pinbarrier.simulation"),
        ("pinbarrier.plant", "pinbarrier.controllers"),
        ("pinbarrier.results", "pinbarrier.controllers"),
    ],
)
def test_low_layers_do_not_import_high_ones(low: str, never: str) -> None:
    graph = _graph()
    seen, todo = set(), [low]
    while todo:
        n = todo.pop()
        for m in graph.get(n, ()):
            if m not in seen and not (n.startswith(m + ".")):
                seen.add(m)
                todo.append(m)
    bad = sorted(m for m in seen if m.startswith(never) and m != low)
    assert not bad, f"{low} reaches {bad}"
