"""Small symbolic helpers shared by the equation modules."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca


def unpack(vector, block) -> SimpleNamespace:
    """Name the entries of a symbolic parameter vector after a params dataclass layout."""
    names = block.layout()
    if vector.numel() != len(names):
        raise ValueError(
            f"unpack: parameter vector has {vector.numel()} entries, {block.__name__} needs {len(names)} {names}"
        )
    return SimpleNamespace(**{n: vector[i] for i, n in enumerate(names)})


def wrap_angle(angle):
    """Angle wrapped to (-pi, pi] (derivative 1 almost everywhere)."""
    return ca.atan2(ca.sin(angle), ca.cos(angle))


def sat(s, eps):
    """Saturation sat(s, eps) = clip(s / eps, -1, 1), elementwise (boundary layer of eq (26))."""
    return ca.fmin(1, ca.fmax(-1, s / eps))


def smooth_sign(x, width):
    """Smooth surrogate tanh(x / width) of sgn(x) (for gradients; exact laws use ca.sign)."""
    return ca.tanh(x / width)


def sym(name: str, n: int = 1):
    return ca.SX.sym(name, n)
