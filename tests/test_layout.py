"""The package's layout: subpackages by layer, no import circle (function bodies and
``__init__`` included), no private name used outside its module, no module too long."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "cpg_mj"
MAX_MODULE_LINES = 600

# The layers, lowest first: a module may import only from its own layer or the ones below.
LAYERS = ("util", "network", "robots", "sim", "metrics", "selection", "output", "studies", "scale")
TOP = ("api", "cli", "__main__")  # above every layer; cpg_mj/__init__.py re-exports the public names


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(path: Path, mods: dict) -> list[tuple[str, list[str], int]]:
    """(imported cpg_mj module, names taken from it, line) for every import anywhere in the file."""
    me = module_name(path)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("cpg_mj"):
                continue
            names = [a.name for a in node.names]
            sub = [n for n in names if f"{target}.{n}" in mods]
            if sub:  # "from cpg_mj.robots import describe": the submodule is what is imported
                found += [(f"{target}.{n}", [], node.lineno) for n in sub]
            rest = [n for n in names if n not in sub]
            if rest:
                found.append((target, rest, node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("cpg_mj"):
                    found.append((a.name, [], node.lineno))
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    g = {}
    for name, path in mods.items():
        deps = set()
        for target, names, _ in _imports(path, mods):
            if target == "cpg_mj" and not names:
                continue
            deps.add(target)
        deps.discard(name)
        g[name] = deps
    return g


def find_cycle(g: dict[str, set[str]]):
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(g.get(n, ())):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state:
                c = visit(d)
                if c:
                    return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(g):
        if n not in state:
            c = visit(n)
            if c:
                return c
    return None


def test_the_checker_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_circle_anywhere():
    cycle = find_cycle(graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def layer_of(name: str) -> int:
    parts = name.split(".")
    if len(parts) == 1:
        return len(LAYERS) + 1  # cpg_mj/__init__.py
    if parts[1] in TOP:
        return len(LAYERS)
    return LAYERS.index(parts[1])


def test_every_module_sits_in_a_layer():
    for name in modules():
        parts = name.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS + TOP or parts[1] == "data" or parts[1] == "assets", name


def test_no_layer_reaches_up():
    bad = []
    for name, deps in graph().items():
        for d in deps:
            if layer_of(d) > layer_of(name):
                bad.append(f"{name} imports {d}")
    assert bad == []


def test_no_private_name_used_outside_its_module():
    mods = modules()
    bad = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text())
        aliases = set()
        for target, names, line in _imports(path, mods):
            if target == name:
                continue
            if target.rpartition(".")[2].startswith("_") and not target.endswith("__init__"):
                bad.append(f"{name}:{line} imports private module {target}")
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{name}:{line} imports {target}.{n}")
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cpg_mj"):
                for a in node.names:
                    if f"{node.module}.{a.name}" in mods:
                        aliases.add(a.asname or a.name)
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("cpg_mj") and a.asname:
                        aliases.add(a.asname)
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                bad.append(f"{name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert bad == []


def test_tests_and_experiments_use_no_private_name_of_the_package():
    bad = []
    for path in sorted(list((ROOT / "tests").glob("*.py")) + list((ROOT / "experiments").glob("*.py"))):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("cpg_mj"):
                bad += [f"{path.name}:{node.lineno} {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert bad == []


def test_no_module_is_too_long():
    long = {n: len(p.read_text().splitlines()) for n, p in modules().items()}
    assert {n: k for n, k in long.items() if k > MAX_MODULE_LINES} == {}


MAX_FUNCTION_LINES = 80
LONG_FUNCTIONS_ALLOWED = {
    "cpg_mj.robots.spec.RobotSpec.bind": "one pass over the model binding every joint, actuator and sensor "
                                         "name, each check with its own message",
}
"""Functions allowed above MAX_FUNCTION_LINES, each with its reason (keep this short)."""


def long_functions() -> dict[str, int]:
    """Qualified name -> length in lines, of every function above MAX_FUNCTION_LINES."""
    out = {}
    for name, path in modules().items():
        def walk(node, prefix):
            for n in ast.iter_child_nodes(node):
                if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    if n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES:
                        out[f"{prefix}.{n.name}"] = n.end_lineno - n.lineno + 1
                    walk(n, f"{prefix}.{n.name}")
                elif isinstance(n, ast.ClassDef):
                    walk(n, f"{prefix}.{n.name}")
        walk(ast.parse(path.read_text()), name)
    return out


def test_no_function_is_too_long_without_a_reason():
    found = long_functions()
    assert set(found) - set(LONG_FUNCTIONS_ALLOWED) == set(), found
    assert len(LONG_FUNCTIONS_ALLOWED) <= 3 and all(r.strip() for r in LONG_FUNCTIONS_ALLOWED.values())


def test_the_long_function_checker_sees_nested_and_method_functions(tmp_path, monkeypatch):
    body = "\n".join(f"        x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "m.py").write_text(f"class C:\n    def f(self):\n{body}\n")
    monkeypatch.setitem(globals(), "modules", lambda: {"m": tmp_path / "m.py"})
    assert long_functions() == {"m.C.f": MAX_FUNCTION_LINES + 1}
