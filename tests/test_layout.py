"""The package's layout: no import cycle between its modules, imports at module top."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "cpg_mj"
# Modules that import a dependency inside a function on purpose (an optional extra, or a
# GL backend that may not load): the reason is written beside each import.
LAZY_OK = {
    # the scenario suite and the speed range are run by the evaluation and build on it:
    # they import config and evaluation at their top, so these two reach them from functions
    "config.py": {"scenarios"},
    "evaluation.py": {"scenarios", "speedrange"},
    "cli.py": {"distributed"},  # sweep's optional extra: checked when the command runs
    "sweep.py": {"distributed"},  # the optional extra, only when a sweep runs
    "render.py": None,  # the GL backend may not load: mujoco's renderer is imported on demand
    "robots.py": {"describe"},  # describe builds RobotSpecs: robots reaches it only from functions
    "videos.py": {"signal"},  # set in the spawned worker process only
    "bench.py": None,  # a benchmark: each measurement imports what it times, after the clock starts
    "_glguard.py": None,
}


def _graph():
    g = {}
    for path in PACKAGE.glob("*.py"):
        name = path.stem
        deps = set()
        for node in ast.parse(path.read_text()).body:  # module-level imports (lazy ones: LAZY_OK)
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                if node.module:
                    deps.add(node.module.split(".")[0])
                else:
                    deps.update(a.name for a in node.names)
        g[name] = deps & {p.stem for p in PACKAGE.glob("*.py")}
    return g


def test_no_import_cycle_between_modules():
    g = _graph()
    g.pop("__init__", None)
    for deps in g.values():
        deps.discard("__init__")
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in sorted(g.get(n, ())):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n)


def test_package_imports_are_at_module_top():
    found = []
    for path in sorted(PACKAGE.glob("*.py")):
        allowed = LAZY_OK.get(path.name, set())
        if allowed is None:
            continue
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom):
                    mod = (node.module or node.names[0].name).split(".")[0]
                elif isinstance(node, ast.Import):
                    mod = node.names[0].name.split(".")[0]
                else:
                    continue
                if mod not in allowed:
                    found.append(f"{path.name}:{node.lineno} {fn.name}() imports {mod}")
    assert found == []
