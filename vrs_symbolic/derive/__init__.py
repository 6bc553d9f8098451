"""The writer of ``derivations/`` (``vrs derive``): the toolkit's derivations checked and printed.

Each item (:mod:`.checks`) is a quantity derived by :mod:`vrs_symbolic.symbolic.derivations`
(the runtime part, which the verifier evaluates) next to the closed form it should equal
(docs/readings.rst; the closed forms live in :mod:`vrs_symbolic.symbolic`), checked over random
samples with a fixed seed, printed as LaTeX and a plain infix form (:mod:`.printer`) and written
as markdown (:mod:`.markdown`). :func:`write_derivations` regenerates the folder; a test fails if
the committed files differ from a fresh run.

The runtime derivations are re-exported here under their old names (``derive.w1_dot_function``, ...).
"""

from __future__ import annotations

from vrs_symbolic.derive.checks import DEFAULT_SAMPLES, DEFAULT_SEED, DerivationItem, derivation_items
from vrs_symbolic.derive.markdown import deviation_bound, render_index, render_item, write_derivations
from vrs_symbolic.derive.printer import to_infix, to_latex
from vrs_symbolic.symbolic.derivations import (
                                               KinematicLaw,
                                               derived_equivalent_torque,
                                               derived_error_model,
                                               derived_l2_dot,
                                               derived_robust_l_dot,
                                               derived_sliding_surface_rate,
                                               derived_w1_dot,
                                               error_model_function,
                                               error_model_general_function,
                                               named_symbols,
                                               w1_dot_function,
)

__all__ = [
    "KinematicLaw",
    "named_symbols",
    "derived_error_model",
    "error_model_function",
    "error_model_general_function",
    "derived_w1_dot",
    "w1_dot_function",
    "derived_sliding_surface_rate",
    "derived_equivalent_torque",
    "derived_l2_dot",
    "derived_robust_l_dot",
    "DerivationItem",
    "derivation_items",
    "render_item",
    "render_index",
    "write_derivations",
    "to_latex",
    "to_infix",
    "DEFAULT_SEED",
    "DEFAULT_SAMPLES",
    "deviation_bound",
]
