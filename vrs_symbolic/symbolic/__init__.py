"""Symbolic layer: CasADi expressions and Function builders, one per equation of the paper.

Nothing here holds a number of a scenario: gains and model parameters enter as symbolic
parameter vectors whose layouts are the dataclasses of :mod:`vrs_symbolic.param_blocks`.
"""

from vrs_symbolic.symbolic._util import unpack, wrap_angle, sat, smooth_sign

__all__ = ["unpack", "wrap_angle", "sat", "smooth_sign"]
