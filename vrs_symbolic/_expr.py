"""Safe evaluation of the small numeric expressions allowed in TOML files ("2*pi/3", "10 + 2.5*sqrt(3)").

The evaluator is bounded: an expression is at most :data:`MAX_LENGTH` characters and
:data:`MAX_NODES` syntax nodes, nested at most :data:`MAX_DEPTH` deep; all arithmetic is in
floats (so ``9**9**9`` overflows at once instead of building a huge integer), and every
failure -- syntax, a name that is not allowed, a domain error, an overflow, a non-finite
result -- is a :class:`~vrs_symbolic.params.ParamError` (a ValueError) that names the argument (``where``) and the value.
"""

from __future__ import annotations

import ast
import math
import numbers
import operator

from vrs_symbolic.errors import ParamError

MAX_LENGTH = 200  # characters of an expression string
MAX_NODES = 100  # syntax-tree nodes of an expression
MAX_DEPTH = 20  # nesting of operations in an expression
_SHOWN = 60  # characters of a rejected value quoted in a message

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_NAMES = {"pi": math.pi, "e": math.e}
_FUNCS = {"sqrt": math.sqrt, "sin": math.sin, "cos": math.cos}


def shown(value, limit: int = _SHOWN) -> str:
    """``repr(value)`` cut to about ``limit`` characters (messages never echo a whole file or row)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def number(value, *, where: str) -> float:
    """A finite float from a TOML number or expression string.

    Parameters
    ----------
    value : int, float or str
        A number, or an expression of numbers, ``pi``, ``e``, ``sqrt``/``sin``/``cos`` and
        ``+ - * / **`` (bounded: see the module doc).
    where : str
        Names the argument in messages (file and key).

    Raises
    ------
    ValueError
        Anything else, or a result that is not a finite float; the message names ``where``.
    """
    if isinstance(value, bool):
        raise ParamError(f"{where}: expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        try:
            out = float(value)
        except OverflowError:
            raise ParamError(f"{where}: expected a finite number, got an integer of {len(str(abs(value)))} digits") from None
    elif isinstance(value, str):
        out = _evaluate(value, where)
    else:
        raise ParamError(f"{where}: expected a number, got {shown(value)} ({type(value).__name__})")
    if not math.isfinite(out):
        raise ParamError(f"{where}: expected a finite number, got {shown(value)}")
    return out


def integer(value, *, where: str, minimum: int | None = None) -> int:
    """An integer from a TOML integer (or an integral number, a numpy integer included), never a truncated float.

    Raises
    ------
    ValueError
        A bool, a non-integral number (``1.5``), a string, or a value below ``minimum``; the
        message names ``where``.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, float)):
        raise ParamError(f"{where}: expected an integer, got {shown(value)} ({type(value).__name__})")
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        raise ParamError(f"{where}: expected an integer, got {value!r}")
    out = int(value)
    if minimum is not None and out < minimum:
        raise ParamError(f"{where}: expected an integer >= {minimum}, got {out!r}")
    return out


def _evaluate(text: str, where: str) -> float:
    if len(text) > MAX_LENGTH:
        raise ParamError(f"{where}: expression too long ({len(text)} characters, at most {MAX_LENGTH}): {shown(text)}")
    try:
        tree = ast.parse(text.replace("π", "pi").strip(), mode="eval").body
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise ParamError(f"{where}: cannot read {shown(text)} as a number ({type(exc).__name__})") from None
    n_nodes = sum(1 for _ in ast.walk(tree))
    if n_nodes > MAX_NODES:
        raise ParamError(f"{where}: expression too large ({n_nodes} terms, at most {MAX_NODES}): {shown(text)}")
    try:
        out = _eval(tree, 0)
    except OverflowError:
        raise ParamError(f"{where}: {shown(text)} overflows (the result exceeds the float range)") from None
    except (ValueError, TypeError, ZeroDivisionError, KeyError, RecursionError) as exc:
        raise ParamError(f"{where}: cannot read {shown(text)} as a number ({exc})") from None
    return out


def _eval(node, depth: int) -> float:
    if depth > MAX_DEPTH:
        raise ValueError(f"nested deeper than {MAX_DEPTH}")
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)  # floats throughout: no unbounded integer arithmetic
    if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
        out = _BINOPS[type(node.op)](_eval(node.left, depth + 1), _eval(node.right, depth + 1))
        if isinstance(out, complex):  # (-8) ** (1/3)
            raise ValueError("the result is not a real number")
        return _finite(out)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_eval(node.operand, depth + 1))
    if isinstance(node, ast.Name) and node.id in _NAMES:
        return _NAMES[node.id]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS \
            and len(node.args) == 1 and not node.keywords:
        return _finite(_FUNCS[node.func.id](_eval(node.args[0], depth + 1)))
    raise ValueError("only numbers, pi, e, sqrt/sin/cos and + - * / ** are allowed")


def _finite(x: float) -> float:
    if not math.isfinite(x):
        raise OverflowError
    return x


def vector(value, n: int, *, where: str) -> list[float]:
    """``n`` finite floats from a TOML list of numbers or expressions (see :func:`number`)."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ParamError(f"{where}: expected a list of {n} numbers, got {shown(value)}")
    return [number(v, where=f"{where}[{i}]") for i, v in enumerate(value)]
