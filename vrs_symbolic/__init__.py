"""vrs-symbolic: virtual-rigid-structure coordinated control, as CasADi expressions.

Layers (one direction of dependency, symbolic <- numeric <- export):

* ``vrs_symbolic.symbolic``: CasADi expressions and ``casadi.Function`` builders, one per
  equation of Wei et al. (2024), no numbers baked in.
* numeric: ``paths``, ``formation``, ``params``, ``sim``, ``metrics``, ``verify``, ``tune``.
* export: ``codegen``, ``report``, ``cli``.
"""

__version__ = "0.1.0"
