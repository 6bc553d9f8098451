"""Interval estimates of a campaign: a Wilson interval for a fraction, bootstrap intervals for quantiles."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vrs_symbolic.params import ParamError

if TYPE_CHECKING:
    from vrs_symbolic.campaign.trials import CampaignSpec

__all__ = ["Z95", "wilson_interval", "claim_holds_count", "mean_interval", "quantile", "bootstrap_quantile_intervals", "QuantileEstimate", "ecdf",
           "varied_columns", "bounded_mask"]

#: the two-sided 95 % normal quantile, Phi^-1(0.975)
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (E. B. Wilson, JASA 22, 1927).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`` with p = successes / n.
    """
    for name, value in (("successes", successes), ("n", n)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ParamError(f"{name}: expected an integer >= 0, got {value!r}")
    if n == 0:
        raise ParamError("n: expected at least one trial, got 0")
    if successes > n:
        raise ParamError(f"successes: expected at most n = {n}, got {successes}")
    p, z2 = successes / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def claim_holds_count(claim, values, refs=None) -> tuple[int, int, tuple[float, float]]:
    """``(k, n, (lo, hi))``: the n runs in which a scenario ``claim`` holds (run i: ``values[i]``
    against ``refs[i]``; ``refs`` None: the claim's own value; a NaN value does not hold), and
    the Wilson 95 % interval of k / n."""
    values = [float(v) for v in values]
    refs = [None] * len(values) if refs is None else list(refs)
    if len(refs) != len(values):
        raise ParamError(f"refs: expected one reference per value ({len(values)}), got {len(refs)}")
    k = sum(bool(math.isfinite(v) and claim.holds(v, r)) for v, r in zip(values, refs))
    return k, len(values), wilson_interval(k, len(values))


def mean_interval(values, confidence: float = 0.95) -> tuple[float, tuple[float, float]]:
    """Mean of ``values`` and its Student-t interval, mean -+ t_{n-1} s / sqrt(n) (n >= 2)."""
    from scipy.stats import t as student_t

    x = np.asarray(values, float)
    if x.ndim != 1 or len(x) < 2 or not np.all(np.isfinite(x)):
        raise ParamError(f"values: expected at least two finite numbers, got shape {x.shape}")
    mean = float(np.mean(x))
    half = float(student_t.ppf(0.5 + confidence / 2, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x)))
    return mean, (mean - half, mean + half)


def _sorted_quantile(v: np.ndarray, q: float) -> np.ndarray:
    """The q-quantile along the last axis of sorted ``v``: linear interpolation between order
    statistics (numpy's default "linear" method), with a +inf order statistic giving +inf."""
    if not 0 <= q <= 1:
        raise ParamError(f"q: expected a probability in [0, 1], got {q!r}")
    n = v.shape[-1]
    pos = q * (n - 1)
    lo = int(math.floor(pos))
    hi, frac = min(lo + 1, n - 1), pos - lo
    a, b = v[..., lo], v[..., hi]
    if frac == 0:
        return a
    with np.errstate(invalid="ignore"):
        out = a + (b - a) * frac
    return np.where(np.isinf(b), math.inf, out)


def quantile(values, q: float) -> float:
    """The q-quantile of ``values`` (linear interpolation, as numpy's default; +inf entries allowed)."""
    return float(_sorted_quantile(np.sort(np.asarray(values, float)), q))


@dataclass(frozen=True)
class QuantileEstimate:
    q: float
    value: float
    ci95: tuple[float, float]


def bootstrap_quantile_intervals(values, qs, *, resamples: int = 2000, seed=0) -> list[QuantileEstimate]:
    """Quantiles of ``values`` with percentile-bootstrap 95 % intervals (Efron and Tibshirani 1993, ch. 13).

    ``resamples`` resamples with replacement, drawn from ``numpy.random.default_rng(seed)``; the
    interval is the 2.5 % and 97.5 % points of the resampled quantiles. +inf values (diverged
    trials) are kept: a quantile that falls on them is +inf.
    """
    x = np.asarray(values, float)
    if x.ndim != 1 or len(x) == 0 or np.any(np.isnan(x)):
        raise ParamError(f"values: expected a non-empty 1-D array without NaN, got shape {x.shape}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(int(resamples), len(x)))
    samples = np.sort(x[idx], axis=1)
    out = []
    for q in qs:
        boot = _sorted_quantile(samples, q)
        out.append(QuantileEstimate(float(q), quantile(x, q), (quantile(boot, 0.025), quantile(boot, 0.975))))
    return out


def ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """Sorted values and their empirical CDF, i / n."""
    x = np.sort(np.asarray(values, float))
    return x, np.arange(1, len(x) + 1) / len(x)


# the trials table (runner and figures both read it)
def varied_columns(header: list[str], spec: CampaignSpec) -> list[str]:
    """The per-trial columns of the varied parameters (for the failure analysis and figures)."""
    scales = [f"{n}_scale" for n in spec.vary.names if f"{n}_scale" in header]
    return scales + [f"{n}_max" for n in ("offset_m", "offset_rad") if spec.vary.get(n) is not None]


def bounded_mask(header: list[str], data: np.ndarray, threshold_m: float) -> np.ndarray:
    """Trials whose max module error after 5 s is below ``threshold_m``, that did not diverge and
    did not break a link (``n_links_broken`` > 0: a connector torn is not a formation held)."""
    col = {c: i for i, c in enumerate(header)}
    max_err = data[:, col["max_pos_err_after_5s_m"]]
    intact = ~(data[:, col["n_links_broken"]] > 0) if "n_links_broken" in col else True  # NaN: no links
    return (data[:, col["diverged"]] == 0) & np.isfinite(max_err) & (max_err < threshold_m) & intact
