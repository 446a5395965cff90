"""Copy functions, classes and constants out of the package's own source, tree-shaken.

A submission must be one file that imports only the testbed's libraries, yet the law it runs
must be the package's, not a hand copy. :func:`extract` reads the package's modules with
:mod:`ast`, starts from the names a template uses and follows every name they reference
(module-level functions, classes, constants, and what those are imported from inside the
package) until nothing new is needed. Classes keep only the methods something calls (by
attribute name) and their dunders. The copies lose their annotations and keep the first line
of their docstrings; imports of outside modules (``numpy``, ``math``, ...) are collected and
returned, relative imports are resolved to the copied definitions.

Refused (:class:`~robotarium_agg.core.errors.ValueRangeError`): a package import inside a
function body, a renamed import of a package name, two different definitions with one name,
a name the package does not define.
"""

from __future__ import annotations

import ast
import builtins
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from ..core.errors import ValueRangeError

__all__ = ["Extracted", "extract", "referenced_names"]

PACKAGE = "robotarium_agg"
PACKAGE_DIR = Path(__file__).resolve().parent.parent
_BUILTINS = frozenset(dir(builtins))


def _module_path(module: str) -> Path:
    base = PACKAGE_DIR.joinpath(*module.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


@dataclass
class _Module:
    name: str
    defs: dict[str, ast.stmt]
    order: list[str]
    package_imports: dict[str, tuple[str, str]]   # alias -> (module, name)
    outside_imports: dict[str, str]               # alias -> import statement


_CACHE: dict[tuple[str, float], _Module] = {}


def _load(module: str) -> _Module:
    path = _module_path(module)
    if not path.is_file():
        raise ValueRangeError(f"module: expected {PACKAGE}.{module} at {path}, got no file")
    key = (module, path.stat().st_mtime)
    if key in _CACHE:
        return _CACHE[key]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    defs: dict[str, ast.stmt] = {}
    order: list[str] = []
    pimp: dict[str, tuple[str, str]] = {}
    oimp: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, ast.ImportFrom):
            if node.module == "__future__":
                continue
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                target = ".".join(base + (node.module.split(".") if node.module else []))
                for a in node.names:
                    pimp[a.asname or a.name] = (target, a.name)
                    if a.asname and a.asname != a.name:
                        raise ValueRangeError(f"{module}: renamed package import "
                                              f"{a.name} as {a.asname} cannot be copied")
            elif node.module and node.module.split(".")[0] == PACKAGE:
                for a in node.names:
                    pimp[a.asname or a.name] = (node.module[len(PACKAGE) + 1:], a.name)
            else:
                for a in node.names:
                    alias = a.asname or a.name
                    asn = f" as {a.asname}" if a.asname else ""
                    oimp[alias] = f"from {node.module} import {a.name}{asn}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                alias = a.asname or a.name.split(".")[0]
                oimp[alias] = f"import {a.name}" + (f" as {a.asname}" if a.asname else "")
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            defs[node.name] = node
            order.append(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for t in targets:  # ``A = ...`` and ``A, B = ...`` (copied once, as written)
                for nm in ([t] if isinstance(t, ast.Name) else
                           t.elts if isinstance(t, ast.Tuple) else []):
                    if isinstance(nm, ast.Name):
                        defs[nm.id] = node
                        order.append(nm.id)
    m = _Module(module, defs, order, pimp, oimp)
    _CACHE[key] = m
    return m


def referenced_names(node: ast.AST) -> tuple[set[str], set[str]]:
    """Names (loaded or stored) and attribute names used anywhere in ``node``, annotations
    excluded."""
    names: set[str] = set()
    attrs: set[str] = set()

    def visit(n: ast.AST) -> None:
        if isinstance(n, ast.Name):
            names.add(n.id)
        elif isinstance(n, ast.Attribute):
            attrs.add(n.attr)
        for fld, value in ast.iter_fields(n):
            if fld in ("annotation", "returns"):
                continue
            for child in (value if isinstance(value, list) else [value]):
                if isinstance(child, ast.AST):
                    visit(child)

    visit(node)
    return names, attrs


def _check_no_package_import(node: ast.AST, where: str) -> None:
    for n in ast.walk(node):
        if isinstance(n, ast.ImportFrom) and (n.level or (n.module or "").startswith(PACKAGE)):
            raise ValueRangeError(f"{where}: imports from the package inside a function "
                                  f"(line {n.lineno}); the copy could not resolve it")


class _Strip(ast.NodeTransformer):
    """Drop annotations and all but the first line of docstrings."""

    def _doc(self, body: list[ast.stmt]) -> list[ast.stmt]:
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            first = body[0].value.value.strip().split("\n\n")[0]
            first = " ".join(line.strip() for line in first.splitlines())
            body[0] = ast.Expr(ast.Constant(first))
        return body

    def visit_FunctionDef(self, node: ast.FunctionDef) -> ast.AST:
        self.generic_visit(node)
        node.returns = None
        for a in [*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs,
                  node.args.vararg, node.args.kwarg]:
            if a is not None:
                a.annotation = None
        node.body = self._doc(node.body)
        return node

    def visit_ClassDef(self, node: ast.ClassDef) -> ast.AST:
        self.generic_visit(node)
        node.body = self._doc(node.body)
        return node

    def visit_AnnAssign(self, node: ast.AnnAssign) -> ast.AST | None:
        if node.value is None:
            return None
        return ast.copy_location(ast.Assign([node.target], node.value), node)


@dataclass
class Extracted:
    """The copied source and where it came from.

    ``source``: the definitions, dependencies first, ready to paste below the imports;
    ``imports``: the outside imports they need (sorted statements); ``origins``: module ->
    names copied from it, in the order they appear in ``source``.
    """

    source: str
    imports: list[str]
    origins: dict[str, list[str]] = field(default_factory=dict)


def _class_methods(node: ast.ClassDef) -> dict[str, ast.stmt]:
    return {b.name: b for b in node.body if isinstance(b, (ast.FunctionDef,
                                                              ast.AsyncFunctionDef))}


def extract(wanted: Iterable[tuple[str, str]], *, template_code: str = "",
            provided: Iterable[str] = ()) -> Extracted:
    """Copy ``wanted`` (``(module, name)`` pairs, modules below ``robotarium_agg``) and
    everything they need.

    Parameters
    ----------
    wanted : iterable of (str, str)
        E.g. ``("core.controller", "switched_law")``.
    template_code : str
        The code that will use the copies: its attribute names decide which methods of a
        copied class are kept.
    provided : iterable of str
        Names the template defines itself (never looked up in the package).

    Returns
    -------
    Extracted
    """
    t_attrs = referenced_names(ast.parse(template_code))[1] if template_code else set()
    provided_set = set(provided)
    needed: dict[tuple[str, str], None] = {}
    attrs = set(t_attrs)
    imports: set[str] = set()
    owner: dict[str, tuple[str, str]] = {}

    def resolve(module: str, name: str) -> tuple[str, str] | None:
        """Where ``name`` as seen in ``module`` is defined; None for outside/builtin names."""
        m = _load(module)
        seen = 0
        while name not in m.defs:
            if name in m.package_imports:
                module, name = m.package_imports[name]
                m = _load(module)
                seen += 1
                if seen > 20:
                    raise ValueRangeError(f"{module}.{name}: import cycle")
                continue
            if name in m.outside_imports:
                imports.add(m.outside_imports[name])
                return None
            return None
        return module, name

    todo = list(wanted)
    visited: set[tuple[str, str]] = set(todo)
    changed = True
    while changed:
        changed = False
        while todo:
            mod, name = todo.pop()
            where = resolve(mod, name)
            if where is None:
                if name not in _BUILTINS and name not in _load(mod).outside_imports:
                    raise ValueRangeError(f"{mod}.{name}: expected a name the module defines "
                                          f"or imports, got none")
                continue
            if where in needed:
                continue
            if name in owner and owner[name] != where:
                raise ValueRangeError(f"{name}: defined in both {owner[name][0]} and "
                                      f"{where[0]}; the single file cannot hold both")
            owner[where[1]] = where
            needed[where] = None
            changed = True
        # names referenced by what is needed (classes: only the methods in use)
        for (mod, name) in list(needed):
            node = _load(mod).defs[name]
            parts: list[ast.AST]
            if isinstance(node, ast.ClassDef):
                meths = _class_methods(node)
                keep = {k for k in meths if (k.startswith("__") and k.endswith("__"))
                        or k in attrs}
                parts = [*node.bases, *node.decorator_list,
                         *[b for b in node.body if not isinstance(b, (ast.FunctionDef,
                                                                      ast.AsyncFunctionDef))
                           or b.name in keep]]
            else:
                parts = [node]
            for part in parts:
                _check_no_package_import(part, f"{mod}.{name}")
                names, a = referenced_names(part)
                if not a <= attrs:
                    attrs |= a
                    changed = True
                for nm in names:
                    if nm in _BUILTINS or nm in provided_set:
                        continue
                    m = _load(mod)
                    if (mod, nm) not in visited and (nm in m.defs or nm in m.package_imports
                                                     or nm in m.outside_imports):
                        visited.add((mod, nm))
                        todo.append((mod, nm))
            if todo:
                changed = True
    # order: modules by first dependency (a module's names after the modules they use)
    mods: dict[str, list[str]] = {}
    for (mod, _name) in needed:
        mods.setdefault(mod, [])
    for mod in mods:
        m = _load(mod)
        mods[mod] = [n for n in dict.fromkeys(m.order) if (mod, n) in needed]
    deps: dict[str, set[str]] = {mod: set() for mod in mods}
    for (mod, name) in needed:
        node = _load(mod).defs[name]
        names, _ = referenced_names(node)
        for nm in names:
            if nm in owner and owner[nm][0] != mod:
                deps[mod].add(owner[nm][0])
    ordered: list[str] = []

    def place(mod: str, stack: tuple[str, ...] = ()) -> None:
        if mod in ordered or mod in stack:
            return
        for d in sorted(deps[mod]):
            place(d, (*stack, mod))
        ordered.append(mod)

    for mod in sorted(mods):
        place(mod)
    chunks: list[str] = []
    for mod in ordered:
        m = _load(mod)
        done: set[int] = set()
        for name in mods[mod]:
            node = m.defs[name]
            if id(node) in done:
                continue
            done.add(id(node))
            node = _copy(node)
            if isinstance(node, ast.ClassDef):
                keep = {k for k in _class_methods(node)
                        if (k.startswith("__") and k.endswith("__")) or k in attrs}
                node.body = [b for b in node.body if not isinstance(b, (ast.FunctionDef,
                                                                        ast.AsyncFunctionDef))
                             or b.name in keep]
            node = _Strip().visit(node)
            if node is None:
                continue
            ast.fix_missing_locations(node)
            chunks.append(ast.unparse(node))
    sep = "\n\n\n"
    return Extracted(source=sep.join(chunks) + "\n", imports=sorted(imports), origins=
                     {mod: mods[mod] for mod in ordered})


def _copy(node: ast.stmt) -> ast.stmt:
    return ast.parse(ast.unparse(node)).body[0]
