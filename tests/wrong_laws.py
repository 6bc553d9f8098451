"""Kinematic laws that are deliberately wrong, for tests that the verifier DETECTS a wrong law.

They are not offered by ``vrs verify --law`` (only real laws are in
:data:`vrs_symbolic.verify.inputs.LAWS`); tests pass them to the library as callables
``law(e, V_r, K_x, K_y, K_th) -> V_c``. Each is eq (21) with one deliberate change.
"""

from __future__ import annotations

import casadi as ca

from vrs_symbolic.symbolic.backstepping import kinematic_law

__all__ = ["kx_flipped", "ky_without_vr", "WRONG_LAWS"]


def kx_flipped(e, V_r, K_x, K_y, K_th):
    """Eq (21) with the sign of K_x flipped: e_x grows (W1dot > 0, and the e_x pole leaves the unit circle)."""
    return kinematic_law(e, V_r, -K_x, K_y, K_th)


def ky_without_vr(e, V_r, K_x, K_y, K_th):
    """omega_c = omega_r + K_y e_y + v_r K_th sin e_th: eq (21) with the v_r factor of K_y dropped."""
    paper = kinematic_law(e, V_r, K_x, K_y, K_th)
    return ca.vertcat(paper[0], V_r[1] + K_y * e[1] + V_r[0] * K_th * ca.sin(e[2]))


#: the wrong laws by name (their ``__name__``, which the verifier reports as the law's name)
WRONG_LAWS = {fn.__name__: fn for fn in (kx_flipped, ky_without_vr)}
