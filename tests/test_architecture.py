"""The package's layers, read from its source: no import cycle, imports only downwards, no private names borrowed.

The layers, bottom up (docs/architecture.md): the foundation (errors, checks,
atomic files, the registry helper), the maths (model, filters, kernel), the
optimiser (``globalcoop.optimize``), the domain (scenarios, evaluator,
trajectory problem, simulation, families, targets), the experiment
(``globalcoop.experiment``), the report (``globalcoop.report``), the command
line, and the package's public face.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "globalcoop"

#: module (dotted, without the package) -> layer; a module may import only modules of its layer or below
LAYERS = {
    "foundation": ("errors", "_checks", "_io", "_registry", "_workers", "_moved"),
    "maths": ("model", "filters", "_kernel", "_lanes"),
    "optimize": ("optimize",),
    "domain": ("robots", "catalogue"),
    "experiment": ("experiment",),
    "report": ("report",),
    "cli": ("cli",),
    "face": ("__init__",),
}
RANK = {layer: i for i, layer in enumerate(LAYERS)}
#: the domain modules that ``import globalcoop.optimize`` must not load
DOMAIN = (
    "robots",
    "robots.scenario",
    "robots.evaluator",
    "model",
    "robots.montecarlo",
    "robots.problem",
    "filters",
    "_kernel",
    "_lanes",
    "robots.testbed",
    "robots.targets",
    "robots.guesses",
    "robots.outputs",
    "robots.replan",
)
MAX_LINES = 700
#: Names with a leading underscore that their library documents as public (a worker's hard exit)
PUBLIC_UNDERSCORED = {"os._exit"}


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" and len(rel.parts) > 1 else rel.parts
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _layer(module: str) -> str:
    top = module.split(".")[0]
    return next(layer for layer, tops in LAYERS.items() if top in tops)


def _resolve(module: str, node: ast.ImportFrom) -> str:
    """The dotted module (relative to the package) an ``ImportFrom`` names."""
    if node.level == 0:
        name = node.module or ""
        return name[len("globalcoop.") :] if name.startswith("globalcoop.") else ("" if name == "globalcoop" else "?")
    is_package = MODULES[module].name == "__init__.py"
    base = module.split(".") if module else []
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
    return ".".join([*base, *([node.module] if node.module else [])])


def _imports(module: str) -> list[tuple[str, str | None, int]]:
    """``(imported module, imported name or None, line)`` of every import, those inside functions included."""
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("globalcoop.") or a.name == "globalcoop":
                    out.append((a.name.removeprefix("globalcoop").lstrip("."), None, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            if target == "?":
                continue
            for a in node.names:
                sub = f"{target}.{a.name}" if target else a.name
                if sub in MODULES:  # "from . import annealing": the submodule itself
                    out.append((sub, None, node.lineno))
                else:
                    out.append((target, a.name, node.lineno))
    return [(t, n, line) for t, n, line in out if t in MODULES]


def _graph() -> dict[str, set[str]]:
    return {m: {t for t, _, _ in _imports(m) if t != m} for m in MODULES}


def _is_within(module: str, target: str) -> bool:
    """A package's ``__init__`` imports its own submodules; that is not an edge between floors."""
    return target.startswith(module + ".") and MODULES[module].name == "__init__.py"


def test_the_import_graph_has_no_cycle():
    graph = {m: {t for t in ts if not _is_within(m, t)} for m, ts in _graph().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = [*stack[stack.index(t) :], t]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_every_import_goes_down_the_layers():
    wrong = []
    for m in MODULES:
        for t, _, line in _imports(m):
            if m == "" or _is_within(m, t):
                continue
            if RANK[_layer(t)] > RANK[_layer(m)]:
                wrong.append(f"{m} ({_layer(m)}) imports {t} ({_layer(t)}) at line {line}")
    assert not wrong, "\n".join(wrong)


def _private_names(module: str) -> set[str]:
    """The private names a module defines: functions, classes, class attributes and attributes it assigns."""
    out = set()
    for node in ast.walk(ast.parse(MODULES[module].read_text(encoding="utf-8"))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.add(node.target.id)
    return {n for n in out if n.startswith("_") and not n.startswith("__")}


def test_no_module_imports_another_modules_private_name():
    borrowed = []
    for m in MODULES:
        for t, name, line in _imports(m):
            if name is not None and name.startswith("_") and not _is_within(m, t):
                borrowed.append(f"{m}:{line} imports {name} from {t}")
        # ``module._name`` on an imported module, or a private attribute of another object's evaluator
        src = MODULES[m].read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(src)):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and isinstance(node.value, ast.Attribute)
                and not (isinstance(node.value.value, ast.Name) and node.value.value.id in ("self", "cls"))
            ):
                borrowed.append(f"{m}:{node.lineno} reads {ast.unparse(node)}")
    assert not borrowed, "\n".join(borrowed)


def test_no_module_reads_a_private_attribute_another_layer_defines():
    """``self.problem._uncounted(X)`` passes the import test: here a private attribute read on an object held
    by another (``self.x._y``, ``obj._y``) must be one that a module of the reader's own layer defines."""
    own: dict[str, set[str]] = {}
    for m in MODULES:
        own.setdefault(_layer(m), set()).update(_private_names(m))
    leaks = []
    for m in MODULES:
        for node in ast.walk(ast.parse(MODULES[m].read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load)):
                continue
            if not node.attr.startswith("_") or node.attr.startswith("__"):
                continue
            if isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"):
                continue  # an object's own attribute
            if isinstance(node.value, ast.Call) and ast.unparse(node.value.func) == "super":
                continue
            if node.attr not in own[_layer(m)] and ast.unparse(node) not in PUBLIC_UNDERSCORED:
                leaks.append(f"{m}:{node.lineno} ({_layer(m)}) reads {ast.unparse(node)}")
    assert not leaks, "\n".join(leaks)


def test_no_module_is_a_giant():
    long = {m: n for m, p in MODULES.items() if m != "_kernel" and (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, long


def test_the_layer_table_names_every_module():
    assert all(_layer(m) for m in MODULES if m)


def test_importing_the_optimiser_loads_no_domain_module():
    code = (
        "import sys, globalcoop.optimize; print(' '.join(sorted(m for m in sys.modules if m.startswith('globalcoop'))))"
    )
    alone = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert "globalcoop.optimize.minimize" in alone and "globalcoop.optimize.peers" in alone
    loaded = {m.removeprefix("globalcoop.") for m in alone}
    assert not loaded & set(DOMAIN), sorted(loaded & set(DOMAIN))
    # and the optimiser works on a function of the user's own without them
    code = (
        "import sys, globalcoop as gc; r = gc.minimize(lambda X: (X**2).sum(axis=1), 'cmaes', budget=200, seed=0, "
        "bounds=([-1.0] * 3, [2.0] * 3)); assert r.nfev == 200 and r.fun < 0.1, r; "
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('globalcoop'))))"
    )
    used = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert not {m.removeprefix("globalcoop.") for m in used} & set(DOMAIN)


def test_a_robot_name_loads_the_domain_with_its_registrations():
    code = (
        "import globalcoop as gc; "
        "print(gc.get_scenario('crossing-test-0').name, type(gc.as_problem(gc.get_scenario('case1'))).__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["crossing-test-0", "TrajectoryProblem"]


def test_globalcoop_holds_few_public_modules_outside_its_packages():
    loose = sorted(p.stem for p in PACKAGE.glob("*.py") if not p.stem.startswith("_"))
    assert len(loose) <= 6, loose


MOVED = [
    ("globalcoop.scenario", "globalcoop.robots.scenario"),
    ("globalcoop.evaluator", "globalcoop.robots.evaluator"),
    ("globalcoop.problem", "globalcoop.robots.problem"),
    ("globalcoop.montecarlo", "globalcoop.robots.montecarlo"),
    ("globalcoop.testbed", "globalcoop.robots.testbed"),
    ("globalcoop.runner", "globalcoop.experiment"),
]


def test_the_former_paths_import_the_same_module_with_a_deprecation_warning():
    code = "import warnings, importlib, sys\n"
    for old, new in MOVED:
        code += (
            "warnings.simplefilter('error', DeprecationWarning)\n"
            f"try:\n    importlib.import_module({old!r})\nexcept DeprecationWarning as w:\n    print('warned', w)\n"
            "warnings.simplefilter('ignore')\n"
            f"print(importlib.import_module({old!r}) is importlib.import_module({new!r}), "
            f"importlib.import_module({new!r}).__spec__.name == {new!r})\n"
        )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    for k, (old, new) in enumerate(MOVED):
        assert lines[2 * k].startswith(f"warned {old} moved to {new}") and lines[2 * k + 1] == "True True", out


def test_the_former_optimiser_core_and_register_warn():
    import importlib
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sys.modules.pop("globalcoop.optimize.core", None)
        core = importlib.import_module("globalcoop.optimize.core")
        from globalcoop.optimize import registry

        assert registry.register is registry.register_method and core.minimize is not None
    assert sum(issubclass(w.category, DeprecationWarning) for w in caught) == 2


def test_no_function_is_a_giant():
    """Issue 38: long bodies are split into run objects and builders; the compiled kernels are exempt."""
    long = []
    for m, p in MODULES.items():
        if m in ("_kernel", "_lanes"):
            continue
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 120:
                long.append(f"{m}.{node.name}: {node.end_lineno - node.lineno + 1} lines")
    assert not long, long
