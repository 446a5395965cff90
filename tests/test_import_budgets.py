"""Each folder of robotarium_agg/ imports only what its budget allows (docs/architecture.md).

Every module is parsed (``ast``), nothing is imported or run. Module-level imports and
function-level (lazy) imports both count, and so do ``importlib.import_module("x")`` and
``optional_import("x", ...)`` calls with a literal name. A violation fails with
``file:line``, the import and the rule it breaks.

The budgets (external = third-party top-level modules beyond the standard library; internal =
subpackages of robotarium_agg; "lazy" = only inside a function):

=============  ==========================================  ===================================
folder         external                                    internal
=============  ==========================================  ===================================
core/          numpy, scipy                                core
io/            numpy                                       core
sim/           numpy, scipy; numba lazy                    core, io
robotarium/    the testbed's libraries (testbed_libraries  core, io; its command-line
               ()); rps only in robotarium/rps_compat/      front ends cli_*.py: viz lazy
testbed/       the testbed's libraries                     core, io, robotarium; viz lazy
baselines/     numpy, scipy; cvxpy, osqp, qdldl lazy       core, sim (the unicycle integrator)
studies/       numpy, scipy; the extras lazy               core, io, sim, baselines; viz lazy
                                                           (a study's command draws its figures)
viz/           numpy; matplotlib and PIL (Pillow, a         core, io, robotarium, studies
               dependency of matplotlib) lazy
top level      (cli.py, __init__.py, __main__.py)          any
=============  ==========================================  ===================================

A folder may always import itself, and a module's ``if __name__ == "__main__":`` block may
import the top-level cli (``python -m robotarium_agg.testbed.bundle`` runs through
``cli.standalone``). What a submission carries (core/, io/, robotarium/) must
also be Python 3.10 source (``TESTBED.python``): it is parsed with ``feature_version=(3, 10)``,
and the standard-library names added after 3.10 that the preflight refuses
(:data:`robotarium_agg.testbed.preflight.PY311_NAMES`) are refused here too.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import robotarium_agg
from robotarium_agg.robotarium.platform import TESTBED
from robotarium_agg.testbed import libraries as _libraries
from robotarium_agg.testbed.preflight import PY311_MODULES, PY311_NAMES

PKG = Path(robotarium_agg.__file__).resolve().parent
ROOT = PKG.parent

#: Import names of the optional extras of pyproject.toml (rps, plot, baselines, dask, fast).
EXTRAS = frozenset({"rps", "matplotlib", "cvxpy", "osqp", "qdldl", "dask", "distributed",
                    "numba"})
SCIENTIFIC = frozenset({"numpy", "scipy"})
TESTBED_LIBS = _libraries.testbed_libraries(include_rps=False)

#: folder -> (external at any level, external only lazily, internal at any level,
#: internal only lazily)
BUDGETS: dict[str, tuple[frozenset[str], frozenset[str], frozenset[str], frozenset[str]]] = {
    "core": (SCIENTIFIC, frozenset(), frozenset({"core"}), frozenset()),
    "io": (frozenset({"numpy"}), frozenset(), frozenset({"core", "io"}), frozenset()),
    "sim": (SCIENTIFIC, frozenset({"numba"}), frozenset({"core", "io", "sim"}), frozenset()),
    "robotarium": (TESTBED_LIBS | {"rps"}, frozenset(),
                   frozenset({"core", "io", "robotarium"}), frozenset()),
    "testbed": (TESTBED_LIBS, frozenset(), frozenset({"core", "io", "robotarium", "testbed"}),
                frozenset({"viz"})),
    "baselines": (SCIENTIFIC, frozenset({"cvxpy", "osqp", "qdldl"}),
                  frozenset({"core", "sim", "baselines"}), frozenset()),
    "studies": (SCIENTIFIC, EXTRAS - {"rps"},
                frozenset({"core", "io", "sim", "baselines", "studies"}), frozenset({"viz"})),
    # PIL: Pillow, which matplotlib itself requires (its GIF writer); animation.py writes GIFs
    "viz": (frozenset({"numpy"}), frozenset({"matplotlib", "PIL"}),
            frozenset({"core", "io", "robotarium", "studies", "viz"}), frozenset()),
}
#: Command-line front ends (``robotarium/cli_*.py``: the ``robotarium-agg info``, ``gains`` and
#: ``run`` subcommands, registered in cli.py by their owning folder) run on the user's machine
#: and never in a submission (test_front_ends_are_never_bundled), so they may also import viz
#: inside a function: ``run`` draws the figures from the log it wrote.
FRONT_END = "cli_*.py"
FRONT_END_LAZY = frozenset({"viz"})
#: Folders whose modules a submission bundle may carry: Python 3.10 only.
SUBMISSION_FOLDERS = ("core", "io", "robotarium")
#: The only place that imports rps.
RPS_HOME = PKG / "robotarium" / "rps_compat"
#: The preflight's runner: a script the testbed venv's Python runs (never imported by the
#: package), which wraps rps's Robotarium to read its counters; it imports rps by design.
RPS_SCRIPTS = frozenset({"testbed/runner.py"})
@dataclass(frozen=True)
class Import:
    """One import found in a module."""

    path: Path
    line: int
    module: str  # absolute dotted name (robotarium_agg.* for internal ones)
    names: tuple[str, ...]  # for ``from m import a, b``
    lazy: bool  # inside a function
    script: bool = False  # under ``if __name__ == "__main__":``

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _dotted(path: Path) -> list[str]:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def _literal_module(node: ast.expr) -> str | None:
    """The module named by a literal (or an f-string's literal head) in an import call."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values and isinstance(node.values[0], ast.Constant):
        head = str(node.values[0].value).split(".")[0]
        return head or None
    return None


def imports_of(path: Path) -> Iterator[Import]:
    """Every import of ``path`` with its line and whether it sits inside a function."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    here = _dotted(path)
    pkg = here if path.name == "__init__.py" else here[:-1]

    def visit(node: ast.AST, lazy: bool, script: bool) -> Iterator[Import]:
        for child in ast.iter_child_nodes(node):
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            guard = script or (isinstance(child, ast.If) and _is_main_guard(child.test))
            if isinstance(child, ast.Import):
                for alias in child.names:
                    yield Import(path, child.lineno, alias.name, (), inner, guard)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = pkg[:len(pkg) - child.level + 1]
                    module = ".".join([*base, *([child.module] if child.module else [])])
                else:
                    module = child.module or ""
                if module != "__future__":
                    yield Import(path, child.lineno, module,
                                 tuple(a.name for a in child.names), inner, guard)
            elif isinstance(child, ast.Call) and child.args:
                fn = child.func
                name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", None)
                if name in ("import_module", "optional_import"):
                    target = _literal_module(child.args[0])
                    if target is not None:
                        yield Import(path, child.lineno, target, (), inner, guard)
            yield from visit(child, inner, guard)

    yield from visit(tree, False, False)


def _is_main_guard(test: ast.expr) -> bool:
    """``__name__ == "__main__"``."""
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name)
            and test.left.id == "__name__" and len(test.comparators) == 1
            and isinstance(test.comparators[0], ast.Constant)
            and test.comparators[0].value == "__main__")


def _folder(path: Path) -> str | None:
    rel = path.relative_to(PKG).parts
    return rel[0] if len(rel) > 1 else None  # None: cli.py, __init__.py, __main__.py


def _internal_targets(imp: Import) -> set[str]:
    """The subpackages of robotarium_agg an import reaches (``from .. import x`` counts x)."""
    parts = imp.module.split(".")
    if parts[0] != "robotarium_agg":
        return set()
    if len(parts) > 1:
        return {parts[1]}
    return {n for n in imp.names if (PKG / n).is_dir() or (PKG / f"{n}.py").is_file()}


def budget_violations(path: Path) -> list[str]:
    """The imports of ``path`` outside its folder's budget, as ``file:line: message``."""
    folder = _folder(path)
    if folder is None:
        return []
    if folder not in BUDGETS:
        return [f"{path.relative_to(ROOT)}: folder {folder!r} has no import budget; add it to "
                f"BUDGETS and docs/architecture.md"]
    ext_any, ext_lazy, int_any, int_lazy = BUDGETS[folder]
    if path.match(FRONT_END):
        int_lazy = int_lazy | FRONT_END_LAZY
    if path.relative_to(PKG).as_posix() in RPS_SCRIPTS:
        ext_any = ext_any | {"rps"}
    out = []
    for imp in imports_of(path):
        top = imp.module.split(".")[0]
        if top == "robotarium_agg":
            for target in _internal_targets(imp):
                if target in int_any or (imp.lazy and target in int_lazy):
                    continue
                if target == "cli" and imp.script:
                    continue  # ``python -m robotarium_agg.<folder>.<module>`` runs through cli
                how = " (allowed only inside a function)" if target in int_lazy else ""
                out.append(f"{imp.where()}: {folder}/ imports robotarium_agg.{target} "
                           f"({imp.module}){how}; {folder}/ may import {sorted(int_any)}")
            continue
        if top == "rps" and not path.is_relative_to(RPS_HOME) and \
                path.relative_to(PKG).as_posix() not in RPS_SCRIPTS:
            out.append(f"{imp.where()}: imports {imp.module}; only robotarium/rps_compat/ "
                       f"imports rps")
            continue
        if folder in SUBMISSION_FOLDERS:
            if imp.module in PY311_MODULES or top in PY311_MODULES:
                out.append(f"{imp.where()}: imports {imp.module}, which Python 3.10 lacks")
            bad = sorted(n for n in imp.names if (imp.module, n) in PY311_NAMES)
            if bad:
                out.append(f"{imp.where()}: imports {bad} from {imp.module}, which Python 3.10 "
                           f"lacks")
        if top in sys.stdlib_module_names or top in ext_any or (imp.lazy and top in ext_lazy):
            continue
        how = " at module level (import it inside the function that needs it)" if (
            top in ext_lazy) else ""
        out.append(f"{imp.where()}: {folder}/ imports {imp.module}{how}; its budget is the "
                   f"standard library + {sorted(ext_any) if len(ext_any) < 10 else 'the testbed libraries'}"
                   f"{' + ' + str(sorted(ext_lazy)) + ' lazily' if ext_lazy else ''}")
    return out


# ---------------------------------------------------------------------------------------------
# The checks
# ---------------------------------------------------------------------------------------------

def test_every_folder_keeps_its_import_budget() -> None:
    problems = [msg for path in _modules() for msg in budget_violations(path)]
    assert not problems, "import budget violations:\n" + "\n".join(problems)


def test_every_folder_has_a_budget_and_the_docs_name_it() -> None:
    folders = {p.name for p in PKG.iterdir() if (p / "__init__.py").is_file()}
    assert folders == set(BUDGETS), f"folders without a budget: {folders - set(BUDGETS)}"
    arch = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    for folder in BUDGETS:
        assert f"`{folder}/`" in arch, f"docs/architecture.md does not list {folder}/"


def test_front_ends_are_never_bundled() -> None:
    """The one widening of a budget (FRONT_END) is safe only if no submission copies them."""
    from robotarium_agg.testbed.submission import METHODS, _extracted

    for name, method in METHODS.items():
        origins = _extracted(method).origins
        carried = [m for m in origins if m.rsplit(".", 1)[-1].startswith("cli_")]
        assert not carried, f"{name} submissions copy from the front ends {carried}"


@pytest.mark.parametrize("folder", SUBMISSION_FOLDERS)
def test_submission_folders_parse_as_python_3_10(folder: str) -> None:
    """What a bundle may carry runs on the testbed's Python 3.10 (TESTBED.python)."""
    bad = []
    for path in sorted((PKG / folder).rglob("*.py")):
        try:
            ast.parse(path.read_text(encoding="utf-8"), filename=str(path),
                      feature_version=TESTBED.python)
        except SyntaxError as exc:
            bad.append(f"{path.relative_to(ROOT)}:{exc.lineno}: {exc.msg}")
    assert not bad, "not Python 3.10 syntax:\n" + "\n".join(bad)


def test_the_extras_are_those_of_pyproject() -> None:
    """EXTRAS above names the import names of pyproject.toml's optional dependencies."""
    tomllib = pytest.importorskip("tomllib")
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    extras = meta["project"]["optional-dependencies"]
    assert {"rps", "plot", "baselines", "dask", "fast"} <= set(extras)
    to_import = {"robotarium-python-simulator": {"rps"}, "matplotlib": {"matplotlib"},
                 "cvxpy": {"cvxpy"}, "osqp": {"osqp"}, "qdldl": {"qdldl"},
                 "dask": {"dask", "distributed"}, "numba": {"numba"}}
    named = set()
    for key in ("rps", "plot", "baselines", "dask", "fast"):
        for req in extras[key]:
            dist = req.split("[")[0].split(">")[0].split("=")[0].split("<")[0].strip()
            named |= to_import[dist]
    assert named == set(EXTRAS)


# ---------------------------------------------------------------------------------------------
# The checker itself, on small made-up modules
# ---------------------------------------------------------------------------------------------

def _fake(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, rel: str, source: str) -> Path:
    root = tmp_path
    pkg = root / "robotarium_agg"
    for folder in BUDGETS:
        (pkg / folder).mkdir(parents=True, exist_ok=True)
        (pkg / folder / "__init__.py").write_text("")
    (pkg / "robotarium" / "rps_compat").mkdir(exist_ok=True)
    path = pkg / rel
    path.write_text(source)
    monkeypatch.setitem(globals(), "PKG", pkg)
    monkeypatch.setitem(globals(), "ROOT", root)
    monkeypatch.setitem(globals(), "RPS_HOME", pkg / "robotarium" / "rps_compat")
    return path


def test_checker_names_file_line_and_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _fake(tmp_path, monkeypatch, "core/bad.py",
                 "import math\nimport numpy as np\n\n\ndef f():\n    import matplotlib\n"
                 "    from ..viz import plots\n")
    msgs = budget_violations(path)
    assert len(msgs) == 2, msgs
    assert msgs[0].startswith("robotarium_agg/core/bad.py:6: core/ imports matplotlib")
    assert msgs[1].startswith("robotarium_agg/core/bad.py:7: core/ imports robotarium_agg.viz")


def test_checker_lazy_rules_and_rps_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _fake(tmp_path, monkeypatch, "baselines/b.py",
                 "import osqp\n\n\ndef f():\n    import cvxpy\n    return optional_import("
                 "'osqp', extra='x', needed_by='y')\n")
    msgs = budget_violations(path)
    assert len(msgs) == 1 and ":1: baselines/ imports osqp at module level" in msgs[0], msgs
    path = _fake(tmp_path, monkeypatch, "robotarium/commands.py",
                 "def f():\n    import importlib\n    return importlib.import_module('rps.robotarium')\n")
    assert budget_violations(path) == [
        "robotarium_agg/robotarium/commands.py:3: imports rps.robotarium; only "
        "robotarium/rps_compat/ imports rps"]
    path = _fake(tmp_path, monkeypatch, "robotarium/rps_compat/detect.py",
                 "import importlib\n\n\ndef f(n):\n    return importlib.import_module(f'rps.{n}')\n")
    assert budget_violations(path) == []
    path = _fake(tmp_path, monkeypatch, "robotarium/x.py",
                 "from typing import Self\nimport tomllib\nimport cvxpy\n")
    msgs = budget_violations(path)
    assert [m.split(": ", 1)[0] for m in msgs] == ["robotarium_agg/robotarium/x.py:1",
                                                   "robotarium_agg/robotarium/x.py:2",
                                                   "robotarium_agg/robotarium/x.py:3"], msgs
