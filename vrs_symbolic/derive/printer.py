"""Printers of CasADi SX expressions for ``derivations/``: LaTeX and a plain infix form."""

from __future__ import annotations

import math

import casadi as ca

__all__ = ["to_infix", "to_latex"]


_GREEK = {"omega": r"\omega", "th": r"\theta", "theta": r"\theta", "gamma": r"\gamma", "eps": r"\varepsilon",
          "mu": r"\mu", "tau": r"\tau", "kappa": r"\kappa"}
_PREC_ADD, _PREC_MUL, _PREC_NEG, _PREC_POW, _PREC_ATOM = 1, 2, 3, 4, 5
_LATEX_SHORT = ("\\sin ", "\\cos ", "\\tan ", "\\tanh ")  # functions printed without parentheses


def _latex_base(word: str) -> str:
    if word.endswith("dot") and len(word) > 3:
        return r"\dot{" + _latex_base(word[:-3]) + "}"
    if word in _GREEK:
        return _GREEK[word]
    if len(word) == 1:
        return word
    return r"\mathrm{" + word + "}"


def _latex_symbol(name: str) -> str:
    parts = name.split("_")
    base = _latex_base(parts[0])
    if len(parts) == 1:
        return base
    subs = ",".join(_GREEK.get(s, s if len(s) <= 2 else r"\mathrm{" + s + "}") for s in parts[1:])
    return f"{base}_{{{subs}}}"


def _const_text(value: float) -> str:
    if math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(float(value))


class _Printer:
    """Tree printer of scalar SX expressions (infix or LaTeX), with operator precedence."""

    def __init__(self, latex: bool):
        self.latex = latex

    def __call__(self, x) -> str:
        return self.expr(x)[0]

    def paren(self, text: str) -> str:
        return rf"\left({text}\right)" if self.latex else f"({text})"

    def wrap(self, item, min_prec: int) -> str:
        text, prec = item
        return self.paren(text) if prec < min_prec else text

    def func(self, name: str, *args) -> tuple[str, int]:
        inner = ", ".join(a[0] for a in args)
        if self.latex:
            op = {"sin": r"\sin", "cos": r"\cos", "tan": r"\tan", "tanh": r"\tanh", "exp": r"\exp",
                  "log": r"\log", "min": r"\min", "max": r"\max", "atan": r"\arctan"}.get(name, rf"\operatorname{{{name}}}")
            if len(args) == 1 and args[0][1] >= _PREC_ATOM and name in ("sin", "cos", "tan", "tanh"):
                return f"{op} {args[0][0]}", _PREC_POW
            return f"{op}{self.paren(inner)}", _PREC_ATOM
        return f"{name}({inner})", _PREC_ATOM

    def expr(self, x) -> tuple[str, int]:
        if x.is_symbolic():
            return (_latex_symbol(x.name()) if self.latex else x.name()), _PREC_ATOM
        if x.is_constant():
            value = float(x)
            text = _const_text(value)
            return (text, _PREC_NEG) if value < 0 else (text, _PREC_ATOM)
        op = x.op()
        args = [self.expr(x.dep(i)) for i in range(x.n_dep())]
        lat = self.latex
        if op == ca.OP_ADD:
            a, b = args
            if x.dep(1).op() == ca.OP_NEG and not x.dep(1).is_symbolic() and not x.dep(1).is_constant():
                inner = self.expr(x.dep(1).dep(0))
                return f"{a[0]} - {self.wrap(inner, _PREC_MUL)}", _PREC_ADD
            return f"{a[0]} + {self.wrap(b, _PREC_MUL if b[1] == _PREC_NEG else _PREC_ADD)}", _PREC_ADD
        if op == ca.OP_SUB:
            a, b = args
            return f"{a[0]} - {self.wrap(b, _PREC_MUL)}", _PREC_ADD
        if op == ca.OP_MUL:
            a, b = args
            sep = r" \, " if lat else "*"
            left_min = _PREC_NEG if a[1] == _PREC_NEG else (_PREC_ATOM if a[1] == _PREC_POW and lat and
                                                             a[0].startswith(_LATEX_SHORT) else _PREC_MUL)
            return f"{self.wrap(a, left_min)}{sep}{self.wrap(b, _PREC_POW)}", _PREC_MUL
        if op == ca.OP_TWICE:
            sep = r" \, " if lat else "*"
            return f"2{sep}{self.wrap(args[0], _PREC_POW)}", _PREC_MUL
        if op in (ca.OP_DIV, ca.OP_INV):
            a, b = (("1", _PREC_ATOM), args[0]) if op == ca.OP_INV else args
            if lat:
                return rf"\frac{{{a[0]}}}{{{b[0]}}}", _PREC_ATOM
            return f"{self.wrap(a, _PREC_MUL)}/{self.wrap(b, _PREC_POW)}", _PREC_MUL
        if op == ca.OP_NEG:
            return f"-{self.wrap(args[0], _PREC_MUL)}", _PREC_NEG
        if op == ca.OP_SQ:
            base = self.wrap(args[0], _PREC_ATOM)
            return (f"{{{base}}}^{{2}}" if lat else f"{base}^2"), _PREC_POW
        if op in (ca.OP_POW, ca.OP_CONSTPOW):
            base, expo = self.wrap(args[0], _PREC_ATOM), args[1][0]
            return (f"{{{base}}}^{{{expo}}}" if lat else f"{base}^{self.wrap(args[1], _PREC_ATOM)}"), _PREC_POW
        if op == ca.OP_SQRT:
            return (rf"\sqrt{{{args[0][0]}}}", _PREC_ATOM) if lat else self.func("sqrt", *args)
        if op == ca.OP_FABS:
            return (rf"\left|{args[0][0]}\right|" if lat else f"|{args[0][0]}|"), _PREC_ATOM
        names = {ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan", ca.OP_TANH: "tanh", ca.OP_EXP: "exp",
                 ca.OP_LOG: "log", ca.OP_SIGN: "sgn", ca.OP_FMIN: "min", ca.OP_FMAX: "max", ca.OP_ATAN2: "atan2",
                 ca.OP_ATAN: "atan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh"}
        if op in names:
            return self.func(names[op], *args)
        cmp = {ca.OP_LT: "<", ca.OP_LE: r"\le" if lat else "<=", ca.OP_EQ: "==", ca.OP_NE: r"\ne" if lat else "!="}
        if op in cmp:
            return f"{self.wrap(args[0], _PREC_MUL)} {cmp[op]} {self.wrap(args[1], _PREC_MUL)}", 0
        if op == ca.OP_IF_ELSE_ZERO:
            return (rf"\left[{args[0][0]}\right] {self.wrap(args[1], _PREC_POW)}" if lat
                    else f"if_else_zero({args[0][0]}, {args[1][0]})"), _PREC_MUL
        if op == ca.OP_NOT:
            return (rf"\lnot {self.wrap(args[0], _PREC_ATOM)}" if lat else f"!{self.wrap(args[0], _PREC_ATOM)}"), _PREC_ATOM
        raise ValueError(f"printer: unsupported CasADi operation {op} in {x}")


def _components(expr) -> list:
    expr = ca.SX(expr)
    return [expr[i] for i in range(expr.numel())]


def to_infix(expr) -> list[str]:
    """Plain infix text of each component of an SX expression (``*``, ``/``, ``^``, ``|.|``)."""
    printer = _Printer(latex=False)
    return [printer(c) for c in _components(expr)]


def to_latex(expr) -> list[str]:
    """LaTeX of each component of an SX expression."""
    printer = _Printer(latex=True)
    return [printer(c) for c in _components(expr)]
