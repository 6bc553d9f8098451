"""Evaluate CasADi ``SXFunction`` s on many samples at once (:class:`ColumnEvaluator`).

The checks of :mod:`vrs_symbolic.verify` sample 10^5 - 10^6 points of the operating region,
and iterate sampled maps on a few columns thousands of times. Converting that many columns to
``casadi.DM`` costs far more than the arithmetic, so two evaluators share one interface:

* ``backend="compiled"`` (default): the function, mapped over a fixed block of columns, is
  generated to C and compiled once (:func:`vrs_symbolic.sim.compiled.compile_function`, cached
  by graph), then called through pre-bound buffers, one block at a time. A call costs
  microseconds whatever the number of columns, which is what the bisections and the sampled
  trajectories need.
* ``backend="numpy"``: the function's own instruction list replayed with numpy ufuncs on
  arrays of samples (the fallback without a C compiler).

Either way the numbers are the CasADi expression's: no law is typed again.
"""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np

__all__ = ["ColumnEvaluator", "EVALUATOR_BACKENDS"]

#: The evaluators of :class:`ColumnEvaluator`.
EVALUATOR_BACKENDS = ("compiled", "numpy")
#: Columns per call of the compiled blocks: large ones for the bulk of many samples, small ones
#: for the rest (the sampled trajectories iterate a few columns thousands of times).
COMPILED_BLOCKS = (64, 4)


def _np_if_else_zero(c, x, out):
    out[:] = np.where(c != 0, x, 0.0)
    return out


def _bool_op(fn):
    def op(a, b, out):
        out[:] = fn(a, b)
        return out
    return op


def _unary_bool(fn):
    def op(a, out):
        out[:] = fn(a)
        return out
    return op


_UNARY = {
    ca.OP_NEG: np.negative, ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_SQRT: np.sqrt, ca.OP_SQ: np.square,
    ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_TAN: np.tan, ca.OP_ASIN: np.arcsin, ca.OP_ACOS: np.arccos,
    ca.OP_ATAN: np.arctan, ca.OP_FLOOR: np.floor, ca.OP_CEIL: np.ceil, ca.OP_FABS: np.abs, ca.OP_SIGN: np.sign,
    ca.OP_SINH: np.sinh, ca.OP_COSH: np.cosh, ca.OP_TANH: np.tanh, ca.OP_ASINH: np.arcsinh,
    ca.OP_ACOSH: np.arccosh, ca.OP_ATANH: np.arctanh, ca.OP_LOG1P: np.log1p, ca.OP_EXPM1: np.expm1,
    ca.OP_NOT: _unary_bool(np.logical_not),
    ca.OP_TWICE: lambda a, out: np.multiply(a, 2.0, out=out),
    ca.OP_INV: lambda a, out: np.divide(1.0, a, out=out),
    ca.OP_ASSIGN: lambda a, out: np.copyto(out, a) or out,
}
_BINARY = {
    ca.OP_ADD: np.add, ca.OP_SUB: np.subtract, ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide,
    ca.OP_POW: np.power, ca.OP_CONSTPOW: np.power, ca.OP_FMIN: np.fmin, ca.OP_FMAX: np.fmax,
    ca.OP_ATAN2: np.arctan2, ca.OP_FMOD: np.fmod, ca.OP_COPYSIGN: np.copysign, ca.OP_HYPOT: np.hypot,
    ca.OP_LT: _bool_op(np.less), ca.OP_LE: _bool_op(np.less_equal), ca.OP_EQ: _bool_op(np.equal),
    ca.OP_NE: _bool_op(np.not_equal), ca.OP_AND: _bool_op(np.logical_and), ca.OP_OR: _bool_op(np.logical_or),
    ca.OP_IF_ELSE_ZERO: _np_if_else_zero,
}


class ColumnEvaluator:
    """Evaluate a CasADi ``SXFunction`` on many samples at once.

    By default (``backend="compiled"``) the function, mapped over a fixed block of columns, is
    compiled to C once and called block by block through pre-bound buffers; with
    ``backend="numpy"`` (and as the fallback without a C compiler) the function's own
    instruction list (``instruction_id`` / ``_input`` / ``_output``) is replayed with numpy
    ufuncs on arrays of samples. Either way the arithmetic is exactly the CasADi expression's
    (no re-typed law), without the cost of converting 10^6-column ``DM`` s.

    Parameters
    ----------
    fun : casadi.Function
        An SX function (MX functions are expanded).
    chunk : int
        Samples per numpy pass (bounds the work memory to ``sz_w * chunk`` doubles).
    backend : {"compiled", "numpy"}
        See the module doc. "compiled" falls back to "numpy", with a warning, when the
        function cannot be compiled (no C compiler).

    Calling it with one array per input, each of shape ``(n_i,)`` / ``(n_i, 1)`` (broadcast) or
    ``(n_i, N)``, returns a list of ``(numel_out_i, N)`` arrays.
    """

    def __init__(self, fun: ca.Function, chunk: int = 32768, backend: str = "compiled"):
        if backend not in EVALUATOR_BACKENDS:
            raise ValueError(f"backend: expected one of {EVALUATOR_BACKENDS}, got {backend!r}")
        f = fun if fun.is_a("SXFunction") else fun.expand()
        self.fun = f
        self.backend = backend
        self._blocks = {}  # compiled blocks by column count, built on first use
        self.chunk = int(chunk)
        self.n_in, self.n_out = f.n_in(), f.n_out()
        self.in_sizes = [f.numel_in(i) for i in range(self.n_in)]
        self.in_nz = [np.array(f.sparsity_in(i).find(), dtype=int) for i in range(self.n_in)]
        self.out_sizes = [f.numel_out(i) for i in range(self.n_out)]
        self.out_nz = [np.array(f.sparsity_out(i).find(), dtype=int) for i in range(self.n_out)]
        self.sz_w = max(1, f.sz_w())
        program = []
        for k in range(f.n_instructions()):
            op = f.instruction_id(k)
            ins, outs = f.instruction_input(k), f.instruction_output(k)
            if op == ca.OP_CONST:
                program.append(("const", outs[0], float(f.instruction_constant(k))))
            elif op == ca.OP_INPUT:
                program.append(("input", outs[0], ins[0], int(self.in_nz[ins[0]][ins[1]])))
            elif op == ca.OP_OUTPUT:
                program.append(("output", ins[0], outs[0], int(self.out_nz[outs[0]][outs[1]])))
            elif op in _UNARY:
                program.append(("unary", outs[0], _UNARY[op], ins[0]))
            elif op in _BINARY:
                program.append(("binary", outs[0], _BINARY[op], ins[0], ins[1]))
            else:
                raise ValueError(f"ColumnEvaluator: CasADi operation {op} of {f.name()} is not supported")
        self.program = program

    def __call__(self, *inputs) -> list[np.ndarray]:
        if len(inputs) != self.n_in:
            raise ValueError(f"{self.fun.name()}: expected {self.n_in} inputs, got {len(inputs)}")
        arrays, n = [], 1
        for i, x in enumerate(inputs):
            a = np.asarray(x, dtype=float)
            if a.ndim <= 1:
                a = a.reshape(-1, 1)
            if a.shape[0] != self.in_sizes[i]:
                raise ValueError(f"{self.fun.name()}: input {i} needs {self.in_sizes[i]} rows, got {a.shape}")
            arrays.append(a)
            if a.shape[1] != 1:
                if n not in (1, a.shape[1]):
                    raise ValueError(f"{self.fun.name()}: inconsistent sample counts {n} and {a.shape[1]}")
                n = a.shape[1]
        if self.backend == "compiled":
            outs = self._run_compiled(arrays, n)
            if outs is not None:
                return outs
        outs = [np.zeros((size, n)) for size in self.out_sizes]
        for start in range(0, n, self.chunk):
            stop = min(n, start + self.chunk)
            self._run(arrays, outs, start, stop)
        return outs

    def named(self, **inputs) -> dict[str, np.ndarray]:
        """The call by the Function's input names, answered by its output names (``name_out``):
        ``ev.named(V=..., tau=...)["d"]``; every input named once (a TypeError naming the missing
        or unknown ones)."""
        names = [self.fun.name_in(i) for i in range(self.n_in)]
        missing, unknown = [n for n in names if n not in inputs], sorted(set(inputs) - set(names))
        if missing or unknown:
            raise TypeError(f"{self.fun.name()}: expected the inputs {names}, got {sorted(inputs)} "
                            f"(missing {missing}, unknown {unknown})")
        outs = self(*(inputs[n] for n in names))
        return {self.fun.name_out(i): out for i, out in enumerate(outs)}

    def _compiled_block(self, columns: int):
        """The function on dense vectors, mapped over ``columns`` columns, compiled (None: no compiler)."""
        if columns not in self._blocks:
            from vrs_symbolic.sim.compiled import FastFunction, compile_function

            f = self.fun
            dense = [ca.SX.sym(f.name_in(i), self.in_sizes[i]) for i in range(self.n_in)]
            outs = f.call([ca.reshape(x, f.size_in(i)) for i, x in enumerate(dense)])
            wrapped = ca.Function(f"{f.name()}_dense", dense, [ca.densify(ca.vec(o)) for o in outs])
            try:
                fast = FastFunction(compile_function(wrapped.map(columns)))
            except RuntimeError as exc:
                warnings.warn(f"{exc}; evaluating {f.name()} with numpy", RuntimeWarning, stacklevel=3)
                self.backend = "numpy"
                return None
            ins = [a.reshape(size, columns, order="F") for a, size in zip(fast._args, self.in_sizes)]
            res = [r.reshape(size, columns, order="F") for r, size in zip(fast._res, self.out_sizes)]
            self._blocks[columns] = (fast, ins, res)
        return self._blocks[columns]

    def _run_compiled(self, arrays, n):
        outs = [np.empty((size, n)) for size in self.out_sizes]
        large, small = COMPILED_BLOCKS
        start = 0
        while start < n:
            B = large if n - start >= large else small  # big blocks for the bulk, small ones for the rest
            block = self._compiled_block(B)
            if block is None:  # no compiler: numpy for everything
                return None
            fast, ins, res = block
            stop = min(n, start + B)
            m = stop - start
            for a, buf in zip(arrays, ins):
                if a.shape[1] == 1:
                    buf[:] = a
                else:
                    buf[:, :m] = a[:, start:stop]
                    if m < B:
                        buf[:, m:] = a[:, start:start + 1]  # pad with a real sample, not zeros (no 0/0)
            fast._trigger()
            for out, r in zip(outs, res):
                out[:, start:stop] = r[:, :m]
            start = stop
        return outs

    def _run(self, arrays, outs, start, stop):
        m = stop - start
        w = np.empty((self.sz_w, m))
        for instr in self.program:
            kind = instr[0]
            if kind == "binary":
                _, o, fn, i0, i1 = instr
                fn(w[i0], w[i1], out=w[o])
            elif kind == "unary":
                _, o, fn, i0 = instr
                fn(w[i0], out=w[o])
            elif kind == "const":
                w[instr[1]].fill(instr[2])
            elif kind == "input":
                _, o, i, row = instr
                a = arrays[i]
                w[o] = a[row, 0] if a.shape[1] == 1 else a[row, start:stop]
            else:  # output
                _, i0, j, row = instr
                outs[j][row, start:stop] = w[i0]

