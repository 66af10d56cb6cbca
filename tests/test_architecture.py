"""The architecture as tests: the import-linter contracts in pyproject.toml hold, no module
import cycle exists anywhere in the package, no function is longer than 80 lines or takes
more than 8 parameters (the compiled kernels aside), the complexity rules are on without
exceptions, and the public API is importable."""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "uamkit"
MAX_FUNCTION_LINES = 80
MAX_PARAMETERS = 8  # outside the compiled kernels (numba.njit), which take arrays by position


def test_import_contracts_hold():
    """`lint-imports` (import-linter) keeps every contract of pyproject.toml."""
    exe = Path(sys.executable).with_name("lint-imports")
    done = subprocess.run(
        [str(exe), "--config", str(ROOT / "pyproject.toml")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 broken" in done.stdout


def test_the_contracts_list_no_exceptions():
    """The layers contract covers every subpackage (exhaustive) and ignores no import."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    for contract in config["contracts"]:
        assert not contract.get("ignore_imports"), contract["name"]
        assert not contract.get("exhaustive_ignores"), contract["name"]
    layers = next(c for c in config["contracts"] if c["type"] == "layers")
    assert layers["exhaustive"] is True


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append(
                        (child, iter(sorted(graph.find_modules_directly_imported_by(child))))
                    )
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    component.append(m)
                    if m == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def test_the_cycle_finder_finds_a_cycle():
    """The check below can fail: a graph with a -> b -> c -> a has that cycle."""
    g = grimp.ImportGraph()
    for a, b in (("x.a", "x.b"), ("x.b", "x.c"), ("x.c", "x.a"), ("x.c", "x.d")):
        g.add_import(importer=a, imported=b)
    assert _cycles(g) == [["x.a", "x.b", "x.c"]]


def test_no_import_cycle_in_the_package():
    """No module of uamkit imports itself through others (imports inside functions count)."""
    graph = grimp.build_graph("uamkit", cache_dir=None)
    assert _cycles(graph) == []


def _functions(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


def test_no_function_is_longer_than_80_lines():
    long = [
        f"{p.relative_to(ROOT)}:{line} {name} ({n} lines)"
        for p in sorted(PACKAGE.rglob("*.py"))
        for name, line, n in _functions(p)
        if n > MAX_FUNCTION_LINES
    ]
    assert long == []


def _compiled(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Whether a function is a numba kernel (decorated ``numba.njit`` or ``njit``)."""
    for d in node.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if getattr(target, "attr", getattr(target, "id", "")) == "njit":
            return True
    return False


def test_no_function_takes_more_than_8_parameters():
    """Wider calls take a bundle (a dataclass or tuple of what belongs together)."""
    wide = []
    for p in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text())):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) or _compiled(node):
                continue
            a = node.args
            names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
            n = len([x for x in names if x not in ("self", "cls")])
            n += (a.vararg is not None) + (a.kwarg is not None)
            if n > MAX_PARAMETERS:
                wide.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({n})")
    assert wide == []


def test_complexity_rules_are_on_without_exceptions():
    """ruff checks C901 (max-complexity 15) and PLR0915 (max-statements 60) on src/, with no
    per-file ignores (`make lint` runs it)."""
    ruff = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]
    lint = ruff["lint"]
    assert {"C901", "PLR0915"} <= set(lint["select"])
    assert lint["mccabe"]["max-complexity"] == 15
    assert lint["pylint"]["max-statements"] == 60
    assert "per-file-ignores" not in lint and "per-file-ignores" not in ruff
    exe = Path(sys.executable).with_name("ruff")
    done = subprocess.run(
        [str(exe), "check", "--select", "C901,PLR0915", str(PACKAGE)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize(
    "name",
    [
        "load_scenario",
        "plan_task",
        "simulate_plan",
        "write_plan_results",
        "SimConfig",
        "PlannerOptions",
        "build_vkc",
        "plan_problem",
        "Plan",
        "TaskSpec",
        "UamkitError",
    ],
)
def test_the_public_api_is_importable(name):
    import uamkit

    assert name in uamkit.__all__
    assert getattr(uamkit, name) is not None


def test_unknown_public_names_are_refused():
    import uamkit

    with pytest.raises(AttributeError, match="no attribute 'plan_everything'"):
        _ = uamkit.plan_everything  # type: ignore[attr-defined]


def _error_classes() -> set[str]:
    """Names of every UamkitError subclass defined in the package (all modules imported)."""
    import importlib
    import pkgutil

    import uamkit
    from uamkit.errors import UamkitError

    for info in pkgutil.walk_packages(uamkit.__path__, "uamkit."):
        if not info.name.startswith("uamkit.peer"):  # imports the optional TrajOpt lazily
            importlib.import_module(info.name)
    importlib.import_module("uamkit.peer.trajopt")
    names, todo = set(), [UamkitError]
    while todo:
        cls = todo.pop()
        names.add(cls.__name__)
        todo.extend(cls.__subclasses__())
    return names


# raised on purpose, and not errors of a uamkit call: the module attribute protocol, and
# argparse's own type-conversion error (argparse turns it into a usage message and exit 2)
NOT_UAMKIT_ERRORS = {"ArgumentTypeError": "uamkit/cli"}


def test_every_error_raised_is_a_uamkit_error():
    """No ``assert`` guards anything in the package, and every ``raise`` raises a subclass of
    UamkitError (or re-raises)."""
    allowed = _error_classes()
    trees = {p: ast.parse(p.read_text()) for p in sorted(PACKAGE.rglob("*.py"))}
    # functions that build an error to raise (``raise ctx.fail(...)``), by their annotation
    allowed |= {
        node.name
        for tree in trees.values()
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef)
        and isinstance(node.returns, ast.Name | ast.Constant)
        and getattr(node.returns, "id", getattr(node.returns, "value", None)) in allowed
    }
    bad = []
    for path, tree in trees.items():
        rel = str(path.relative_to(ROOT / "src"))
        # a module's __getattr__ says "no such name" as Python asks: AttributeError
        lookups = {
            id(n)
            for f in ast.walk(tree)
            if isinstance(f, ast.FunctionDef) and f.name == "__getattr__"
            for n in ast.walk(f)
            if isinstance(n, ast.Raise)
        }
        for node in ast.walk(tree):
            if id(node) in lookups:
                continue
            if isinstance(node, ast.Assert):
                bad.append(f"{rel}:{node.lineno} assert")
            if not isinstance(node, ast.Raise) or node.exc is None:
                continue
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            name = exc.attr if isinstance(exc, ast.Attribute) else getattr(exc, "id", "?")
            if name in allowed or rel.startswith(NOT_UAMKIT_ERRORS.get(name, "-")):
                continue
            if name in ("exc", "error", "err"):  # a caught exception raised again
                continue
            bad.append(f"{rel}:{node.lineno} raise {name}")
    assert bad == []


def test_an_internal_error_is_one_line_and_exit_3(monkeypatch, capsys):
    """A bug (here injected) is reported in one line naming where it happened; with
    UAMKIT_DEBUG set the traceback comes through."""
    import uamkit.cli.model as model_cli
    from uamkit.cli.main import main

    def broken(args):
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(model_cli, "run", broken)
    assert main(["model"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uamkit model: internal error: ZeroDivisionError")
    monkeypatch.setenv("UAMKIT_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["model"])


@pytest.mark.parametrize(
    ("old", "new"), [("Flight", "SimulatedFlight"), ("WorldSpec", "SceneSpec")]
)
def test_a_renamed_public_name_still_works_and_says_its_new_name(old, new):
    """The names of 0.1 that were renamed load the new object for one more release, warning."""
    import uamkit

    with pytest.warns(DeprecationWarning, match=f"uamkit.{old} is now uamkit.{new}"):
        value = getattr(uamkit, old)
    assert value is getattr(uamkit, new)
    assert old not in uamkit.__all__ and new in uamkit.__all__


def test_no_formatter_exceptions_in_the_package():
    """No `# fmt: skip` in src/: the kernels take named bundles (uamkit.records), so no call is
    long enough to need one."""
    marked = [
        f"{p.relative_to(ROOT)}:{k}"
        for p in sorted(PACKAGE.rglob("*.py"))
        for k, line in enumerate(p.read_text().splitlines(), start=1)
        if "fmt: skip" in line or "fmt: off" in line
    ]
    assert marked == []
