"""The layout's rules, read from the source: rooms import only from rooms below them, no import cycles,
and ``domain``, ``cone`` and ``scaling`` never import ``vcc``."""
from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# vcc's rooms from the bottom up; a module may import from its own room and from the levels below it, never
# from a sibling on its own level (the chamber and the element test share what they share through lab/)
LEVELS = (("units",), ("schema",), ("engine",), ("io",), ("analysis",), ("lab",), ("chamber", "element"),
          ("diagnose",), ("tools",), ("cli",))
LAYERS = tuple(room for level in LEVELS for room in level)
RANK = {room: i for i, level in enumerate(LEVELS) for room in level}


def _modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _imports(name: str, path: Path):
    """(imported module, line, inside a function) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    funcs = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    inner = {id(c) for f in funcs for c in ast.walk(f) if c is not f}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno, id(node) in inner
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                mod = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            yield mod, node.lineno, id(node) in inner
            for a in node.names:      # 'from vcc.x import y' where y is a module
                yield f"{mod}.{a.name}", node.lineno, id(node) in inner


def _room(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "vcc" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in RANK else None


def test_every_vcc_module_is_in_a_room():
    loose = [m for m, p in _modules("vcc") if m != "vcc" and _room(m) is None]
    assert not loose, f"modules outside the rooms {LAYERS}: {loose}"


def test_rooms_import_only_from_rooms_below():
    bad = []
    for name, path in _modules("vcc"):
        room = _room(name)
        if room is None:
            continue
        for mod, line, _ in _imports(name, path):
            target = _room(mod)
            if target is not None and target != room and RANK[target] >= RANK[room]:
                bad.append(f"{path.relative_to(ROOT)}:{line} ({room}) imports {mod} ({target})")
    assert not bad, "imports upwards or sideways:\n" + "\n".join(sorted(set(bad)))


def test_domain_cone_scaling_never_import_vcc():
    bad = [f"{p.relative_to(ROOT)}:{line} imports {mod}" for pkg in ("domain", "cone", "scaling")
           for name, p in _modules(pkg) for mod, line, _ in _imports(name, p) if mod.split(".")[0] == "vcc"]
    assert not bad, "\n".join(bad)


def test_no_module_level_import_cycles():
    known = {m for m, _ in _modules("vcc")}
    graph = defaultdict(set)
    for name, path in _modules("vcc"):
        for mod, _, inner in _imports(name, path):
            if not inner and mod in known and mod != name:
                graph[name].add(mod)
    state, stack, cycles = {}, [], []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in graph[u]:
            if state.get(v) == 1 and not v.startswith(u + "."):   # a package importing its own module is fine
                cycles.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v)
        stack.pop()
        state[u] = 2

    for m in sorted(known):
        if m not in state:
            visit(m)
    # 'vcc' (the public API) imports its rooms, which import each other through 'vcc.x' packages: only
    # cycles that do not pass through a package __init__ are real
    real = [c for c in cycles if not any((ROOT / c_.replace(".", "/") / "__init__.py").exists() for c_ in c)]
    assert not real, "import cycles: " + "; ".join(" -> ".join(c) for c in real)


# imports inside functions: only heavy or optional dependencies (loaded on first use), an import guarded by
# try/except ImportError, or one whose line (or the line above) says why in a comment
LAZY_OK = {"matplotlib", "pyvista", "mpi4py"}


def test_imports_inside_functions_only_where_they_say_why():
    bad = []
    for name, path in _modules("vcc"):
        src = path.read_text().split("\n")
        tree = ast.parse("\n".join(src))
        guarded = {id(n) for t in ast.walk(tree) if isinstance(t, ast.Try) for b in t.body for n in ast.walk(b)}
        for f in ast.walk(tree):
            if not isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(f):
                if not isinstance(node, (ast.Import, ast.ImportFrom)):
                    continue
                mod = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                said = "#" in src[node.lineno - 1] or src[node.lineno - 2].strip().startswith("#")
                if (mod or "").split(".")[0] not in LAZY_OK and id(node) not in guarded and not said:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {mod} inside a function")
    assert not bad, "\n".join(sorted(set(bad)))
