"""The stability map of ``vrs verify --map``: control rate against reference speed.

For each (rate, v_r) the spectral radius of the linearised one-period map (max over a grid of
|omega_r| <= omega_r_max), for the paper's law eq (21) and, when the gain set switches it on,
its rate-aware law; for both inner-loop models of
:data:`~vrs_symbolic.verify.sampled_map.INNER_LOOPS`. Next to it the analytic boundary of the
paper's law for straight motion (ideal tracking), and simulated runs of a
scenario at several rates (largest module reference speed, diverged or not).
The analytic boundary is :func:`~vrs_symbolic.verify.discrete.analytic_straight_line_condition`
per rate: v_r T < min(2 K_th / K_y, 2 / K_th) while 0 < K_x T < 2 (0 where the e_x channel is
unstable).
The figure is drawn by :func:`vrs_symbolic.verify.figure.write_stability_map`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from vrs_symbolic.params import GainSet, RateAwareOptions
from vrs_symbolic.verify.discrete import analytic_straight_line_condition
from vrs_symbolic.verify.inputs import _positive_finite, resolve_gains
from vrs_symbolic.verify.sampled_map import INNER_LOOPS
from vrs_symbolic.verify.schedule import law_spectral_radius

__all__ = ["stability_map", "simulated_runs"]


DEFAULT_RATES_HZ = tuple(np.unique(np.concatenate([np.geomspace(2.0, 100.0, 40), [5.0, 10.0, 20.0, 50.0]])))


def _runs_rate_aware_law(gs: GainSet) -> bool:
    """Whether the gain set's module controller differs from eq (21): a switch of the law is on (the speed cap
    alone changes the VRS, not the law the map linearises)."""
    return gs.rate_aware_options.kinematic


def stability_map(gains=None, *, rates_hz: Sequence[float] = DEFAULT_RATES_HZ,
                  vr_max: float = 15.0, omega_r_max: float = 1.0, n_v: int = 80, n_omega: int = 5) -> dict[str, Any]:
    """Spectral radius over (rate, v_r) for the paper's law and the gain set's rate-aware law.

    Returns
    -------
    dict
        ``rates_hz``, ``vr_mps``, ``laws`` (``{"paper": {inner_loop: rho[n_rate, n_v]}, ...}``;
        ``"rate_aware"`` only when the gain set switches it on), ``analytic_vr_bound_mps``
        (the ``vr_bound_mps`` of :func:`~vrs_symbolic.verify.discrete.analytic_straight_line_condition`
        per rate), ``analytic_condition`` (its ``condition`` text), the gains.
    """
    gs: GainSet = resolve_gains(gains)
    rates = np.asarray([_positive_finite("rates_hz", r) for r in rates_hz], float)
    vr_max = _positive_finite("vr_max", vr_max)
    v = np.linspace(vr_max / n_v, vr_max, n_v)
    omegas = np.linspace(-omega_r_max, omega_r_max, n_omega if n_omega % 2 else n_omega + 1)
    V, W = np.meshgrid(v, omegas)
    laws: dict[str, Any] = {"paper": None}
    if _runs_rate_aware_law(gs):
        laws["rate_aware"] = gs.rate_aware_options
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, opts in laws.items():
        out[name] = {}
        for il in INNER_LOOPS:
            rho = np.empty((rates.size, v.size))
            for i, f in enumerate(rates):
                r = law_spectral_radius(gs.module, gs.rate_aware, opts, f, V.ravel(), W.ravel(), inner_loop=il)
                rho[i] = r.reshape(V.shape).max(axis=0)
            out[name][il] = rho
    m = gs.module
    analytic = [analytic_straight_line_condition(m, f) for f in rates]
    return dict(rates_hz=rates, vr_mps=v, omega_r_max=float(omega_r_max), laws=out,
                options=gs.rate_aware_options.to_dict(), source=str(gs.source), K=(m.K_x, m.K_y, m.K_th),
                analytic_vr_bound_mps=np.array([a["vr_bound_mps"] for a in analytic]),
                analytic_condition=analytic[0]["condition"])


def simulated_runs(scenario: str, gains=None, rates_hz: Sequence[float] = (5.0, 10.0, 20.0, 50.0)) -> list[dict]:
    """A scenario simulated at several control rates: the largest module reference speed and whether it diverged.

    Run with the gain set's module gains and the paper's law (``law = "paper"``) and, when the
    gain set switches it on, with its rate-aware law (``law = "rate_aware"``).
    """
    import dataclasses

    from vrs_symbolic.params import RateAwareGains
    from vrs_symbolic.sim import simulate

    gs = resolve_gains(gains)
    sets = {"paper": dataclasses.replace(gs, rate_aware_options=RateAwareOptions(), rate_aware=RateAwareGains())}
    if _runs_rate_aware_law(gs):
        sets["rate_aware"] = gs
    runs = []
    for law, g in sets.items():
        for f in rates_hz:
            r = simulate(scenario, gains=g, control_rate_hz=float(f))
            vr = r.modules.logs["V_r"][:, :, 0] if r.modules is not None else np.zeros((1, 1))
            runs.append(dict(law=law, rate_hz=float(f), vr_max_mps=float(np.nanmax(vr)), diverged=bool(r.diverged),
                             t_end_s=float(r.t[-1])))
    return runs
