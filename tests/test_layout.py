"""The package's architecture as a test: imports run one way, from `cli` down to `config`,
there are no import cycles, and no module reaches into another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mjx_landing"

#: Layer of each sub-package: a module may import its own sub-package and lower layers.
#: `analysis` reads result tables only (no JAX), so it sits beside `plant`, above config.
LAYERS = {
    "errors": 0,
    "config": 1,
    "plant": 2,
    "analysis": 2,
    "control": 3,
    "sim": 4,
    "campaign": 5,
    "paper": 6,
    "replay": 6,
    "tuning": 7,
    "cli": 8,
    "__init__": 9,
    "__main__": 9,
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The project module a dotted import name refers to (a module or a package)."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(mod: str, path: Path) -> list[tuple[str, int, str | None]]:
    """(imported module, line, imported attribute or None) of every import in ``path``,
    top level or inside functions."""
    tree = ast.parse(path.read_text())
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("mjx_landing"):
                    out.append((_resolve(a.name), node.lineno, None))
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")
                up = up[: len(up) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            if not base.startswith("mjx_landing"):
                continue
            for a in node.names:
                full = f"{base}.{a.name}"
                if full in MODULES:
                    out.append((full, node.lineno, None))
                else:
                    out.append((_resolve(base), node.lineno, a.name))
    return [x for x in out if x[0] is not None]


def _layer(mod: str) -> tuple[str, int]:
    parts = mod.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    return top, LAYERS[top]


def test_every_subpackage_has_a_layer():
    tops = {_layer(m)[0] for m in MODULES}
    assert tops <= set(LAYERS), sorted(tops - set(LAYERS))


def test_imports_run_one_way():
    bad = []
    for mod, path in MODULES.items():
        top, level = _layer(mod)
        for dep, line, attr in _imports(mod, path):
            if dep == "mjx_landing" and attr == "__version__":
                continue  # the root package's one constant (its __init__ imports lazily)
            dtop, dlevel = _layer(dep)
            if dtop != top and dlevel >= level:
                bad.append(f"{path.relative_to(PKG.parent)}:{line} ({top}) imports {dep}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles():
    graph = {m: {d for d, _, _ in _imports(m, p) if d != m} for m, p in MODULES.items()}
    # A package's __init__ re-exporting its modules is not a cycle through them.
    for m in graph:
        graph[m] = {d for d in graph[m] if not m.startswith(d + ".")}
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d) :] + [d]))
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "\n".join(cycles)


def _private_uses(path: Path, aliases: dict[str, str]) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in aliases
            and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):
            out.append(f"{path.name}:{node.lineno} {aliases[node.value.id]}.{node.attr}")
    return out


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_no_private_names_across_modules(mod):
    path = MODULES[mod]
    tree = ast.parse(path.read_text())
    bad = []
    aliases: dict[str, str] = {}
    for dep, line, attr in _imports(mod, path):
        if attr is not None and attr.startswith("_") and not attr.startswith("__"):
            bad.append(f"line {line}: from {dep} import {attr}")
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mjx_landing"):
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full in MODULES:
                    aliases[a.asname or a.name] = full
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    aliases[a.asname] = a.name
    bad += _private_uses(path, aliases)
    assert not bad, "\n".join(bad)


def test_no_module_is_huge():
    """Modules of one concept: none over 900 lines (most are a few hundred)."""
    sizes = {m: len(p.read_text().splitlines()) for m, p in MODULES.items()}
    big = {m: n for m, n in sizes.items() if n > 900}
    assert not big, big
