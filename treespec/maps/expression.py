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

from ..errors import SpecError, did_you_mean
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


class ExpressionError(Exception):
    def __init__(self, message: str, col: int):
        super().__init__(message)
        self.col = col


class Translator:
    """Checks an expression (``check``) and builds it in CasADi (``build``)."""

    def __init__(self, sizes: dict[str, int]):
        self.sizes = sizes  # variable name -> vector size

    def parse(self, text: str) -> ast.expr:
        try:
            return ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            raise ExpressionError(f"syntax error: {exc.msg}", exc.offset or 1) from None

    def build(self, node: ast.expr, env: dict[str, ca.SX]) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in BINARY:
            return BINARY[type(node.op)](self.build(node.left, env), self.build(node.right, env))
        if isinstance(node, ast.UnaryOp) and type(node.op) in UNARY:
            return UNARY[type(node.op)](self.build(node.operand, env))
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
        return FUNCTIONS[fn.id](*args)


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
                issues.append(ctx.smap.issue((*ctx.path, "expr", i),
                                             f"{exc} (at character {exc.col} of '{text}')"))
        if issues:
            raise SpecError(issues)
        return len(self.trees)

    def _env(self, x, P) -> dict:
        return {"x": x, **{n: P[p.offset:p.offset + p.size] for n, p in self.params.items.items()}}

    def expression(self, x, P):
        env = self._env(x, P)
        return ca.vertcat(*[self.translator.build(t, env) for t in self.trees])
