"""`derived` values of a sweep: a small arithmetic language over parameter names, never
`eval`, bounded in size and in every value it computes.

    Lp: "Lv * ratio"        Kd: "2 * (Kp / 10) ** 0.5"        seed: "sample // 2 + 7"

Operators: + - * / // % ** and unary + -; operands: numbers and parameter names whose
values are numbers. Limits (each refusal is a `ConfigError` naming the expression):
MAX_LENGTH characters, MAX_NODES syntax-tree nodes (a name or a number is 2 or 1, an
operator 2), MAX_DEPTH levels of nesting (each term of a chain `a + b + c` is one), and
every intermediate value finite with magnitude at most MAX_MAGNITUDE (a power is checked
before it is computed, so `9 ** 9 ** 9` is refused at once instead of running for hours).
"""

from __future__ import annotations

import ast
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable

from ilc_pin.errors import ConfigError

MAX_LENGTH = 500
MAX_NODES = 500
MAX_DEPTH = 100
MAX_MAGNITUDE = 1e300

_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
    ast.Pow: operator.pow}
_UNARY: dict[type, Callable[[Any], Any]] = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_SYMBOL = {ast.MatMult: "@", ast.BitAnd: "&", ast.BitOr: "|", ast.BitXor: "^",
           ast.LShift: "<<", ast.RShift: ">>", ast.Invert: "~", ast.Not: "not"}
_HOW = ("use + - * / // % ** on numbers and parameter names, e.g. \"2 * Lv\"; at most "
        f"{MAX_LENGTH} characters, {MAX_NODES} syntax nodes and {MAX_DEPTH} levels of "
        "nesting")


def shown(expr: str, limit: int = 80) -> str:
    """The expression as quoted in messages, cut to `limit` characters."""
    text = expr if len(expr) <= limit else expr[:limit - 3] + "..."
    return repr(text)


@dataclass(frozen=True)
class Expression:
    """A parsed, checked `derived` expression; `where` names it in errors (its path)."""

    text: str
    tree: ast.expr
    where: str

    @property
    def names(self) -> set[str]:
        return {n.id for n in ast.walk(self.tree) if isinstance(n, ast.Name)}

    def fail(self, why: str) -> ConfigError:
        return ConfigError(f"'derived.{self.where}': {shown(self.text)}: {why}")

    def evaluate(self, values: dict[str, Any]) -> int | float:
        """The value with these parameter values (int if every operand is an int)."""
        return self._value(self.tree, values, 0)

    def _value(self, node: ast.expr, values: dict[str, Any], depth: int) -> Any:
        if isinstance(node, ast.Constant):
            return self._number(node.value, "the number")
        if isinstance(node, ast.Name):
            return self._number(values[node.id], f"parameter '{node.id}'")
        if isinstance(node, ast.UnaryOp):
            return self._checked(_UNARY[type(node.op)](self._value(node.operand, values,
                                                                     depth + 1)))
        assert isinstance(node, ast.BinOp)
        left = self._value(node.left, values, depth + 1)
        right = self._value(node.right, values, depth + 1)
        if isinstance(node.op, ast.Pow):
            self._check_power(left, right)
        try:
            return self._checked(_BINARY[type(node.op)](left, right))
        except ZeroDivisionError:
            raise self.fail(f"division by zero (with {_pair(left, right)})") from None
        except OverflowError:
            raise self.fail(f"a value beyond {MAX_MAGNITUDE:g} (with {_pair(left, right)})"
                            ) from None

    def _number(self, value: Any, what: str) -> int | float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(f"{what} is {_short(value)}, not a number; derived values are "
                            "arithmetic of numeric parameters")
        return self._checked(value)

    def _checked(self, value: Any) -> int | float:
        if isinstance(value, complex):
            raise self.fail("the result is a complex number (a negative number to a "
                            "fractional power)")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.fail(f"a value is not finite ({value}); keep every step within "
                            f"+-{MAX_MAGNITUDE:g}")
        if abs(value) > MAX_MAGNITUDE:
            raise self.fail(f"a value beyond +-{MAX_MAGNITUDE:g} (about "
                            f"10^{math.log10(abs(value)):.3g}); keep every step within it")
        return value

    def _check_power(self, base: int | float, exponent: int | float) -> None:
        """Refuse a ** b whose magnitude would exceed MAX_MAGNITUDE, before computing it."""
        if base == 0:
            if exponent < 0:
                raise self.fail("zero to a negative power")
            return
        size = exponent * math.log10(abs(base))  # log10 |base ** exponent|
        if size > math.log10(MAX_MAGNITUDE):
            raise self.fail(f"{_short(base)} ** {_short(exponent)} is about 10^{size:.3g}, "
                            f"beyond {MAX_MAGNITUDE:g}")


def _pair(a: Any, b: Any) -> str:
    return f"{_short(a)} and {_short(b)}"


def _short(value: Any, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def parse_expression(text: str, where: str, source: str) -> Expression:
    """Parse and check a `derived` expression; `ConfigError` naming it otherwise."""
    def fail(why: str) -> ConfigError:
        return ConfigError(f"{source}: 'derived.{where}': {shown(text)}: {why}; {_HOW}")

    if len(text) > MAX_LENGTH:
        raise fail(f"{len(text)} characters, more than {MAX_LENGTH}")
    try:
        tree = ast.parse(text, mode="eval").body
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise fail("not an arithmetic expression") from None
    nodes = list(ast.walk(tree))
    if len(nodes) > MAX_NODES:
        raise fail(f"{len(nodes)} syntax nodes, more than {MAX_NODES}")
    if _depth(tree) > MAX_DEPTH:
        raise fail(f"nested more than {MAX_DEPTH} levels deep (each term of a chain of + "
                   "or * is one level)")
    for node in nodes:
        op = getattr(node, "op", None)
        if type(op) in _SYMBOL:
            raise fail(f"the operator {_SYMBOL[type(op)]} is not supported")
        if not isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Load,
                                 *_BINARY, *_UNARY)):
            raise fail("not an arithmetic expression")
        if isinstance(node, ast.Constant) and (isinstance(node.value, bool) or not
                                               isinstance(node.value, (int, float))):
            raise fail(f"{_short(node.value)} is not a number")
    return Expression(text, tree, where)


def _depth(tree: ast.expr) -> int:
    """Nesting depth of the tree, without recursion (MAX_DEPTH is checked after this)."""
    deepest, todo = 0, [(tree, 1)]
    while todo:
        node, depth = todo.pop()
        deepest = max(deepest, depth)
        todo += [(child, depth + 1) for child in ast.iter_child_nodes(node)
                 if not isinstance(child, (ast.operator, ast.unaryop, ast.expr_context))]
    return deepest
