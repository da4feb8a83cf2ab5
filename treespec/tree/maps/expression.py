"""``expression``: one math expression per output, parsed by a whitelist.

The text is parsed with Python's ``ast`` module (parsing only, nothing is
executed) and translated node by node into CasADi; any construct not in the
whitelist is an error. Names: ``x`` (the parent's coordinates, ``x[i]``),
the spec's parameters (``target[0]``, or a scalar parameter by name), ``pi``.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from typing import Any

import casadi as ca

from ...errors import SpecError, did_you_mean
from .base import EdgeMap, MapContext

FUNCTIONS: dict[str, Callable[..., Any]] = {
    "sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "asin": ca.asin, "acos": ca.acos,
    "atan": ca.atan, "atan2": ca.atan2, "sinh": ca.sinh, "cosh": ca.cosh, "tanh": ca.tanh,
    "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt, "abs": ca.fabs, "fmin": ca.fmin,
    "fmax": ca.fmax,
}
ARITY = {"atan2": 2, "fmin": 2, "fmax": 2}
BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.Pow: operator.pow,
}
UNARY: dict[type, Callable[[Any], Any]] = {ast.USub: operator.neg, ast.UAdd: operator.pos}
CONSTANTS = {"pi": math.pi}
RESERVED = frozenset({"x", *CONSTANTS, *FUNCTIONS})  # no parameter may take these names
# bounds on one expression: far above a hand-written formula, far below what exhausts
# Python's parser or CasADi (a 20,000-character expression ended in a RecursionError)
MAX_LENGTH = 4000
MAX_NODES = 2000
MAX_DEPTH = 50


class ExpressionError(Exception):
    def __init__(self, message: str, col: int):
        super().__init__(message)
        self.col = col


class Translator:
    """Checks an expression (``check``) and builds it in CasADi (``build``)."""

    def __init__(self, sizes: dict[str, int]):
        self.sizes = sizes  # variable name -> vector size

    def parse(self, text: str) -> ast.expr:
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"the expression is {len(text)} characters long; at most "
                                  f"{MAX_LENGTH} (split it over nodes)", 1)
        if _nesting(text) > MAX_DEPTH:
            raise ExpressionError(f"the expression nests parentheses or brackets deeper than "
                                  f"{MAX_DEPTH}", 1)
        try:
            tree = ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            raise ExpressionError(f"syntax error: {exc.msg}", exc.offset or 1) from None
        except (RecursionError, MemoryError, ValueError):
            raise ExpressionError("the expression is too deeply nested to parse", 1) from None
        count = sum(1 for _ in ast.walk(tree))
        if count > MAX_NODES or _depth(tree) > MAX_DEPTH:
            raise ExpressionError(f"the expression has {count} terms or nests deeper than "
                                  f"{MAX_DEPTH}; at most {MAX_NODES} terms (split it over "
                                  "nodes)", 1)
        return tree

    def build(self, node: ast.expr, env: dict[str, ca.SX]) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float) \
                and not isinstance(node.value, bool):
            try:
                value = float(node.value)
            except OverflowError:
                value = math.inf
            if not math.isfinite(value):
                raise ExpressionError(f"the number '{ast.unparse(node)[:20]}' is not a finite "
                                      "double", node.col_offset + 1)
            return value
        if isinstance(node, ast.BinOp) and type(node.op) in BINARY:
            return _folded(node, BINARY[type(node.op)], self.build(node.left, env),
                           self.build(node.right, env))
        if isinstance(node, ast.UnaryOp) and type(node.op) in UNARY:
            return _folded(node, UNARY[type(node.op)], self.build(node.operand, env))
        if isinstance(node, ast.Name):
            return self._name(node, env)
        if isinstance(node, ast.Subscript):
            return self._subscript(node, env)
        if isinstance(node, ast.Call):
            return self._call(node, env)
        raise ExpressionError(f"'{ast.unparse(node)}' is not allowed; use numbers, + - * / **, "
                              f"x[i], parameters and the functions {', '.join(FUNCTIONS)}",
                              node.col_offset + 1)

    def _name(self, node: ast.Name, env):
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id not in self.sizes:
            raise ExpressionError(f"unknown name '{node.id}'"
                                  + did_you_mean(node.id, [*self.sizes, *CONSTANTS]),
                                  node.col_offset + 1)
        if self.sizes[node.id] != 1:
            raise ExpressionError(f"'{node.id}' is a vector of size {self.sizes[node.id]}; "
                                  f"index it, e.g. {node.id}[0]", node.col_offset + 1)
        return env[node.id][0]

    def _subscript(self, node: ast.Subscript, env):
        base, index = node.value, node.slice
        if not isinstance(base, ast.Name) or base.id not in self.sizes:
            raise ExpressionError(f"only x and parameters can be indexed, not "
                                  f"'{ast.unparse(base)}'", node.col_offset + 1)
        if not (isinstance(index, ast.Constant) and type(index.value) is int):
            raise ExpressionError("an index must be a literal integer", node.col_offset + 1)
        if not 0 <= index.value < self.sizes[base.id]:
            raise ExpressionError(f"index {index.value} out of range for '{base.id}' of size "
                                  f"{self.sizes[base.id]}", node.col_offset + 1)
        return env[base.id][index.value]

    def _call(self, node: ast.Call, env):
        fn = node.func
        if not isinstance(fn, ast.Name) or fn.id not in FUNCTIONS:
            name = ast.unparse(fn)
            raise ExpressionError(f"unknown function '{name}'" + did_you_mean(name, FUNCTIONS),
                                  node.col_offset + 1)
        want = ARITY.get(fn.id, 1)
        if node.keywords or len(node.args) != want:
            raise ExpressionError(f"{fn.id} takes {want} argument(s)", node.col_offset + 1)
        args = [self.build(a, env) for a in node.args]
        if all(isinstance(a, float) for a in args):  # constant: fold in Python, checked
            return _folded(node, lambda *v: float(FUNCTIONS[fn.id](*v)), *args)
        return FUNCTIONS[fn.id](*args)


def _folded(node: ast.expr, op, *args):
    """``op(*args)``; when every argument is a constant, the folded value must be finite."""
    if not all(isinstance(a, float) for a in args):
        return op(*args)
    try:
        value = op(*args)
    except (OverflowError, ZeroDivisionError, ValueError):
        value = math.nan
    if isinstance(value, complex) or not math.isfinite(value):
        raise ExpressionError(f"'{ast.unparse(node)[:40]}' is a constant that is not a finite "
                              "number (overflow, division by zero or outside the function's "
                              "domain)", node.col_offset + 1)
    return value


def _nesting(text: str) -> int:
    """The deepest nesting of brackets in ``text`` (checked before Python's parser sees it)."""
    depth = deepest = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in ")]}":
            depth -= 1
    return deepest


def _depth(node: ast.AST) -> int:
    """The depth of an expression tree, without recursion."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        item, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((child, d + 1) for child in ast.iter_child_nodes(item))
    return deepest


class _Env(dict):
    """x, and each parameter sliced from P only when an expression names it (a tree with
    many parameters and many expression nodes would otherwise slice them all per node)."""

    def __init__(self, x, P, params):
        super().__init__(x=x)
        self._P, self._params = P, params

    def __missing__(self, name: str):
        p = self._params.items[name]
        value = self[name] = self._P[p.offset:p.offset + p.size]
        return value


class Expression(EdgeMap):
    type = "expression"

    def check(self, ctx: MapContext) -> int:
        sizes = {"x": ctx.in_dim, **{n: p.size for n, p in ctx.params.items.items()}}
        self.translator = Translator(sizes)
        self.params = ctx.params
        self.trees, issues = [], []
        trial = self._env(ca.SX.sym("x", ctx.in_dim), ca.SX.sym("P", ctx.params.size))
        for i, text in enumerate(self.spec.expr):
            try:
                tree = self.translator.parse(text)
                self.translator.build(tree, trial)  # checks names, indices, calls
                self.trees.append(tree)
            except ExpressionError as exc:
                shown = text if len(text) <= 80 else text[:77] + "..."
                issues.append(ctx.smap.issue((*ctx.path, "expr", i),
                                             f"{exc} (at character {exc.col} of '{shown}')"))
        if issues:
            raise SpecError(issues)
        return len(self.trees)

    def _env(self, x, P) -> dict:
        return _Env(x, P, self.params)

    def expression(self, x, P):
        env = self._env(x, P)
        return ca.vertcat(*[self.translator.build(t, env) for t in self.trees])
