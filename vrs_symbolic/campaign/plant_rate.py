"""The plant rate a position tolerance allows, measured against the reference mode (issue 23 item 1).

The reference mode is RK4 at :data:`REFERENCE_PLANT_RATE_HZ` (1 kHz: 100 substeps per 10 Hz
period). A scenario declares its ``plant_rate_hz`` with ``plant_tolerance_m``, the tolerance it
keeps of the reference mode: the shipped ones below 1 kHz declare the rate :func:`choose_plant_rate`
measured (tests/test_plant_rate.py checks each against a run in the reference mode). :func:`choose_plant_rate`
picks the lowest rate of a ladder whose run stays within a position tolerance (default
:data:`DEFAULT_TOLERANCE_M`, 1e-6 m) of the reference run: every module position at every
control instant and every metric in metres. It measures (one reference run and one run per
rate): no a-priori error bound holds in closed loop, where the sensors' quantisation, noise and
the diverging cases amplify an integration difference of 1e-9 m to millimetres or metres
(``bench/bench_plant_rate.py`` prints the ladder of every shipped scenario). The choice pays for
itself in work that runs one scenario many times; ``simulate(plant_rate_hz=)`` and
``vrs simulate --plant-rate`` then run at it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["REFERENCE_PLANT_RATE_HZ", "DEFAULT_TOLERANCE_M", "RateDeviation", "PlantRateChoice", "metres_of",
           "plant_rate_ladder", "choose_plant_rate"]

REFERENCE_PLANT_RATE_HZ = 1000.0
DEFAULT_TOLERANCE_M = 1e-6


def metres_of(metrics: dict, prefix: str = "") -> dict:
    """Every finite figure in metres (key ending ``_m``) of a metrics dict, per module and link too, by dotted key."""
    out = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            out.update(metres_of(value, f"{prefix}{key}."))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out.update(metres_of(item, f"{prefix}{key}[{i}]."))
        elif key.endswith("_m") and isinstance(value, float) and math.isfinite(value):
            out[prefix + key] = value
    return out


@dataclass(frozen=True)
class RateDeviation:
    """A run at ``rate_hz`` against the reference run."""

    rate_hz: float
    position_m: float  # largest module position deviation over the control instants (inf: other run length)
    metric_m: float  # largest deviation of a metric in metres
    metric: str  # which one
    same_length: bool  # both runs lasted as long (neither diverged earlier than the other)

    def within(self, tolerance_m: float) -> bool:
        return self.same_length and self.position_m <= tolerance_m and self.metric_m <= tolerance_m


@dataclass(frozen=True)
class PlantRateChoice:
    """The lowest rate of the ladder within the tolerance (``rate_hz``; the reference rate when none is)."""

    rate_hz: float
    reference_hz: float
    tolerance_m: float
    deviations: tuple[RateDeviation, ...]


def plant_rate_ladder(control_rate_hz: float, reference_hz: float = REFERENCE_PLANT_RATE_HZ,
                      divisors=(2, 4, 5, 10)) -> list[float]:
    """The reference rate divided by ``divisors``, kept where it is a whole multiple of the control rate, descending."""
    for name, v in (("control_rate_hz", control_rate_hz), ("reference_hz", reference_hz)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
    n0 = round(reference_hz / control_rate_hz)
    if n0 < 1 or abs(reference_hz / control_rate_hz - n0) > 1e-9:
        raise ValueError(f"reference_hz: expected a whole multiple of control_rate_hz ({control_rate_hz:g}), "
                         f"got {reference_hz!r}")
    for d in divisors:
        if isinstance(d, bool) or not isinstance(d, int) or d < 2:
            raise ValueError(f"divisors: expected integers >= 2, got {d!r}")
    return sorted({n0 // d * float(control_rate_hz) for d in divisors if n0 // d >= 1} - {float(reference_hz)},
                  reverse=True)


def choose_plant_rate(scenario, *, tolerance_m: float = DEFAULT_TOLERANCE_M, divisors=(2, 4, 5, 10),
                      reference_hz: float = REFERENCE_PLANT_RATE_HZ, **simulate_kwargs) -> PlantRateChoice:
    """The lowest plant rate of the ladder whose run of ``scenario`` stays within ``tolerance_m`` of
    the reference mode (it and every higher rate of the ladder), measured.

    Parameters
    ----------
    scenario : str, path-like or Scenario
        As :func:`vrs_symbolic.sim.simulate` takes it (with a formation: the plant rate is the modules').
    tolerance_m : float
        Position tolerance, m (default 1e-6 m).
    divisors : sequence of int
        The ladder: ``reference_hz / d`` for each, where a whole multiple of the control rate.
    reference_hz : float
        The reference mode's rate (1000 Hz).
    **simulate_kwargs
        Passed to every :func:`~vrs_symbolic.sim.simulate` call (gains, seed, duration_s, ...).
    """
    from vrs_symbolic.metrics import compute_metrics
    from vrs_symbolic.sim import plan_loop, simulate

    if isinstance(tolerance_m, bool) or not isinstance(tolerance_m, (int, float)) or not (
            math.isfinite(tolerance_m) and tolerance_m > 0):
        raise ValueError(f"tolerance_m: expected a finite number > 0, got {tolerance_m!r}")
    if "plant_rate_hz" in simulate_kwargs:
        raise TypeError("plant_rate_hz: choose_plant_rate sets it; pass reference_hz and divisors instead")
    sc = plan_loop(scenario).scenario
    control = float(simulate_kwargs.get("control_rate_hz") or sc.control_rate_hz)
    if not sc.is_formation:
        raise ValueError(f"scenario: {sc.name!r} has no formation, so no module plant to integrate")
    ladder = plant_rate_ladder(control, reference_hz, tuple(divisors))
    ref = simulate(scenario, plant_rate_hz=reference_hz, **simulate_kwargs)
    m_ref = metres_of(compute_metrics(ref))
    found, chosen, ok = [], float(reference_hz), True
    for rate in ladder:
        try:
            res = simulate(scenario, plant_rate_hz=rate, **simulate_kwargs)
        except ValueError as exc:  # refused before the run: RK4 unstable for the stiffest link at this step
            if not str(exc).startswith("plant_rate_hz"):
                raise
            found.append(RateDeviation(rate, math.inf, math.inf, "refused: " + str(exc).split(";")[0], False))
            ok = False
            continue
        m = metres_of(compute_metrics(res))
        same = res.modules.X.shape == ref.modules.X.shape
        pos = float(np.max(np.abs(res.modules.X[..., :2] - ref.modules.X[..., :2]))) if same else math.inf
        devs = {k: abs(m[k] - m_ref[k]) for k in m_ref if k in m}
        devs.update({k: math.inf for k in m_ref.keys() ^ m.keys()})  # a figure only one run has
        key, worst = max(devs.items(), key=lambda kv: kv[1]) if devs else ("-", 0.0)
        dev = RateDeviation(rate, pos, worst, key, same)
        found.append(dev)
        ok = ok and dev.within(tolerance_m)
        if ok:
            chosen = rate
    return PlantRateChoice(chosen, float(reference_hz), float(tolerance_m), tuple(found))
