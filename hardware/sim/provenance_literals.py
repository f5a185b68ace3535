"""The numbers written inside the simulated cell's code that no provenance entry covers.

The registry (hardware.sim.provenance) enumerates named constants; a number written straight into a formula
would escape it. :func:`scan` walks the syntax tree of every module of the simulated cell (:data:`SCAN_MODULES`)
and reports each numeric literal that is neither the value of a registered constant (a module constant, a
config default, a material's or a stack's field, an inline sensor literal) nor a number the short allow-list
:data:`ALLOWED` calls non-physical: identities and signs, squares and halves, indices and array shapes, unit
conversions, numerical guards, the range of an 8-bit image, a config field's validation bounds. Everything else
is a constant of the simulated cell and must become a named constant with an entry; ``ltdom sim provenance
--check`` (and so ``make test``) fails until it does.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

SCAN_MODULES = (
    "hardware.sim.materials",
    "hardware.sim.physics",
    "hardware.sim.world",
    "hardware.sim.render",
    "hardware.sim.stacks",
    "hardware.sim.perception",
    "hardware.sim.trials",
    "hardware.sim.identity",
    "hardware.sim.plant",
    "hardware.sim.version",
    "hardware.trial",
    "hardware.tactile.sim",
    "hardware.ft.sim",
    "hardware.camera.sim",
    "hardware.hand.sim",
    "hardware.arm.sim",
    "hardware.recycler.sim",
)
"""The simulated cell's modules whose every numeric literal is registered or allowed. Not scanned: the
registry itself (provenance, provenance_entries, this module) and hardware.tactile.base, the real sensor's
driver, whose sim-relevant numbers (FIELD_SHAPE, TactileConfig's defaults) are enumerated constants."""

FIELD_TABLES: Mapping[str, frozenset[str]] = {
    "hardware.sim.materials": frozenset({"MATERIALS", "Material"}),
    "hardware.sim.stacks": frozenset(
        {"STACKS", "StackSpec", "_PAPER", "_TOWEL", "_SHIRT", "_SWATCH", "_BAG", "_ROUND"}
    ),
}
"""Module-level tables (and the dataclasses whose defaults fill them) that the registry enumerates field by
field (material.<m>.<field>, stack.<s>.<field>): their numbers are registered there."""

ALLOWED: Mapping[str, str] = {
    "identity": "0, 1 and -1: the identities of sums and products, a sign, an empty count",
    "square-half": "2 as an exponent, a divisor or a factor, 0.5 as an exponent: squares, halves, doubles, roots",
    "power-of-two": "an integer power of 2 (a bit width: the range of a seed)",
    "index": "inside a subscript: indices, slices, the axes of an array",
    "shape": "an integer giving an array's shape or axes, or a count of components or random draws (the size "
    "of a numpy constructor or draw, reshape, transpose, linspace's count, spawn's count, range's bound, axis=)",
    "unit": "1000, 0.001 and 1e6 as a factor or divisor: mm per m, m per mm, mm^2 per m^2",
    "guard": "a magnitude of 1e-6 or less (a tolerance or a division guard), and the bounds of a clip inside "
    "exp or cosh (an overflow guard)",
    "8-bit": "255 as a clip bound: the range of an 8-bit image",
    "validation": "the ge/gt/le/lt bounds of a config field: what the config accepts, not what the cell runs with",
}
"""The non-physical numbers a scanned module may write without an entry, by rule, with why each is not a
constant of the simulated cell."""

_SHAPE_CALLS = frozenset(
    {
        "zeros",
        "ones",
        "empty",
        "eye",
        "identity",
        "standard_normal",
        "random",
        "reshape",
        "spawn",
        "range",
        "zeros_like",
        "broadcast_to",
        "transpose",
        "moveaxis",
    }
)
_SIZED_DRAWS = frozenset({"normal", "uniform", "integers", "full"})
"""Calls whose third positional argument (or size=/shape=) is a shape: rng.normal(loc, scale, size)."""
_SHAPE_KEYWORDS = frozenset({"size", "shape", "axis", "num"})
_OVERFLOW = frozenset({"exp", "cosh", "sinh"})
_VALIDATION = frozenset({"ge", "gt", "le", "lt"})
_UNITS = frozenset({1000.0, 0.001, 1e6})


@dataclass(frozen=True)
class Found:
    """A numeric literal of a scanned module that no entry covers and no rule allows."""

    module: str
    line: int
    function: str
    """``Class.method``, ``function`` or ``<module>``."""
    value: float

    def __str__(self) -> str:
        return f"{self.module}:{self.line} ({self.function}): {self.value:g}"


def _number(node: ast.AST) -> float | None:
    if (
        isinstance(node, ast.Constant)
        and isinstance(node.value, int | float)
        and not isinstance(node.value, bool)
    ):
        return float(node.value)
    return None


def _call_name(node: ast.AST | None) -> str:
    if isinstance(node, ast.Call):
        f = node.func
        return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
    return ""


class _Tree:
    """A module's syntax tree with parent links."""

    def __init__(self, source: str) -> None:
        self.root = ast.parse(source)
        self.parent: dict[int, ast.AST] = {}
        for node in ast.walk(self.root):
            for child in ast.iter_child_nodes(node):
                self.parent[id(child)] = node

    def up(self, node: ast.AST) -> ast.AST | None:
        return self.parent.get(id(node))

    def ancestors(self, node: ast.AST) -> Iterator[ast.AST]:
        p = self.up(node)
        while p is not None:
            yield p
            p = self.up(p)

    def function(self, node: ast.AST) -> str:
        names = [
            a.name
            for a in self.ancestors(node)
            if isinstance(a, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
        ]
        return ".".join(reversed(names)) or "<module>"


def _operand(tree: _Tree, node: ast.AST) -> tuple[ast.AST, ast.AST | None]:
    """The expression a literal stands for (through a sign and np.float32()/float()) and its parent."""
    cur, p = node, tree.up(node)
    while p is not None and (
        (isinstance(p, ast.UnaryOp) and isinstance(p.op, ast.USub | ast.UAdd))
        or (_call_name(p) in ("float32", "float64", "float", "int") and len(getattr(p, "args", [])) == 1)
    ):
        cur, p = p, tree.up(p)
    return cur, p


def _is_shape(tree: _Tree, node: ast.AST, value: float) -> bool:
    if value != int(value):
        return False
    cur, p = node, tree.up(node)
    while isinstance(p, ast.Tuple | ast.List | ast.BinOp | ast.UnaryOp):  # (n, 3), 2 * n + 1
        cur, p = p, tree.up(p)
    if isinstance(p, ast.keyword):
        return p.arg in _SHAPE_KEYWORDS
    if not isinstance(p, ast.Call):
        return False
    name, args = _call_name(p), list(p.args)
    if cur not in args:
        return False
    i = args.index(cur)
    return (
        name in _SHAPE_CALLS
        or (name in _SIZED_DRAWS and i == 2)
        or (name == "full" and i == 0)
        or (name == "linspace" and i == 2)
    )


def _rule(tree: _Tree, node: ast.AST, value: float) -> str | None:
    """The ALLOWED rule that covers this literal, or None."""
    if value in (0.0, 1.0, -1.0):
        return "identity"
    if any(isinstance(a, ast.Subscript) and _within(tree, node, a.slice) for a in tree.ancestors(node)):
        return "index"
    if 0.0 < abs(value) <= 1e-6:
        return "guard"
    cur, p = _operand(tree, node)
    if isinstance(p, ast.keyword) and p.arg in _VALIDATION:
        return "validation"
    if isinstance(p, ast.BinOp):
        if isinstance(p.op, ast.Pow) and p.right is cur and (value in (2.0, 0.5)):
            return "square-half"
        if isinstance(p.op, ast.Pow) and value == int(value) and _number(p.left) == 2.0:
            return "power-of-two"
        if value == 2.0 and (
            isinstance(p.op, ast.Mult) or (isinstance(p.op, ast.Div | ast.FloorDiv) and p.right is cur)
        ):
            return "square-half"
        if abs(value) in _UNITS and isinstance(p.op, ast.Mult | ast.Div):
            return "unit"
    if _is_shape(tree, node, value):
        return "shape"
    if _call_name(p) == "clip" and p is not None and _call_name(_operand(tree, p)[1] or p) in _OVERFLOW:
        return "guard"
    if abs(value) == 255.0 and _call_name(p) == "clip":
        return "8-bit"
    return None


def _within(tree: _Tree, node: ast.AST, top: ast.AST) -> bool:
    return node is top or any(a is top for a in tree.ancestors(node))


def _registered_spans(tree: _Tree, registered_names: frozenset[str], tables: frozenset[str]) -> set[int]:
    """Nodes inside the values of registered module constants, field tables and config class bodies."""
    skip: set[int] = set()
    for stmt in tree.root.body:
        names: list[str] = []
        if isinstance(stmt, ast.Assign):
            for t in stmt.targets:
                names += [
                    e.id for e in (t.elts if isinstance(t, ast.Tuple) else [t]) if isinstance(e, ast.Name)
                ]
        elif isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            names = [stmt.target.id]
        elif isinstance(stmt, ast.ClassDef):
            names = [stmt.name]
        if names and all(n in registered_names or n in tables for n in names):
            skip |= {id(n) for n in ast.walk(stmt)}
    return skip


InlineKey = tuple[str, str, float]
"""(module, ``Class.method``, literal) of an inline entry."""


def scan_source(
    module: str,
    source: str,
    registered_names: frozenset[str],
    inline: frozenset[InlineKey] = frozenset(),
) -> list[Found]:
    """The literals of one module's source that are not registered and not allowed."""
    tree = _Tree(source)
    skip = _registered_spans(tree, registered_names, FIELD_TABLES.get(module, frozenset()))
    found: list[Found] = []
    for node in ast.walk(tree.root):
        value = _number(node)
        if value is None or id(node) in skip:
            continue
        fn = tree.function(node)
        if (module, fn, value) in inline or _rule(tree, node, value) is not None:
            continue
        found.append(Found(module, getattr(node, "lineno", 0), fn, value))
    return sorted(found, key=lambda f: (f.module, f.line, f.value))


def module_source(module: str) -> str:
    """A scanned module's source text (tests replace it to plant a literal)."""
    return inspect.getsource(importlib.import_module(module))


def scan(
    registered: Callable[[str], frozenset[str]],
    inline: frozenset[InlineKey],
    modules: tuple[str, ...] = SCAN_MODULES,
    source: Callable[[str], str] | None = None,
) -> list[Found]:
    """Every unregistered, unallowed literal of the scanned modules.

    ``registered(module)`` gives the module's top-level names whose values the registry enumerates (its
    registered constants and config classes).
    """
    read = source or module_source
    out: list[Found] = []
    for m in modules:
        out += scan_source(m, read(m), registered(m), inline)
    return out


__all__ = ["ALLOWED", "FIELD_TABLES", "SCAN_MODULES", "Found", "module_source", "scan", "scan_source"]
