"""The plant integration rate (issue 23 item 1): ``simulate(plant_rate_hz=)`` and ``vrs simulate --plant-rate``.

1000 Hz (100 RK4 substeps per 10 Hz period) is the reference mode and every shipped scenario's
declared rate, so the default mode is the reference mode. A coarser plant is an option: on a
smooth linked case it stays within the 1e-6 m position tolerance, measured here;
``bench/bench_plant_rate.py`` prints the deviations of every shipped scenario (the closed loops
with sensors, and those that diverge, amplify them past it: the reason the default stays).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from helpers import vrs

from vrs_symbolic.catalog import shipped
from vrs_symbolic.metrics import compute_metrics
from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import load_scenario
from vrs_symbolic.sim import simulate

REFERENCE_HZ = 1000.0
TOLERANCE_M = 1e-6


def _metres(metrics: dict, prefix: str = "") -> dict:
    """Every figure in metres of ``metrics`` (per module and per link too), by dotted key."""
    out = {}
    for key, value in metrics.items():
        if isinstance(value, dict):
            out.update(_metres(value, f"{prefix}{key}."))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if isinstance(item, dict):
                    out.update(_metres(item, f"{prefix}{key}[{i}]."))
        elif key.endswith("_m") and isinstance(value, float):
            out[prefix + key] = value
    return out


def test_the_plant_rate_sets_the_substeps_and_is_recorded():
    res = simulate("exp2", duration_s=3.0, plant_rate_hz=500)
    assert res.scenario.plant_substeps == 50
    assert compute_metrics(res)["config"]["plant_rate_hz"] == 500.0


def test_a_coarser_plant_on_a_smooth_linked_case_stays_within_the_tolerance():
    ref = simulate("exp2", duration_s=20.0, plant_rate_hz=REFERENCE_HZ)
    res = simulate("exp2", duration_s=20.0, plant_rate_hz=500)
    assert float(np.max(np.abs(res.modules.X[..., :2] - ref.modules.X[..., :2]))) <= TOLERANCE_M
    m, m_ref = _metres(compute_metrics(res)), _metres(compute_metrics(ref))
    assert max(abs(m[k] - m_ref[k]) for k in m_ref) <= TOLERANCE_M


@pytest.mark.parametrize("value,error", [(333, ParamError), (-5.0, ValueError), (float("nan"), ValueError),
                                         ("fast", TypeError)])
def test_bad_plant_rates_are_refused_naming_the_argument(value, error):
    with pytest.raises(error, match="plant_rate_hz"):
        simulate("exp2", duration_s=1.0, plant_rate_hz=value)


def test_the_control_and_plant_rates_are_checked_together():
    # 300 Hz is not a multiple of 200 Hz but is of 100 Hz: given together, the pair is what is checked
    res = simulate("exp2", duration_s=1.0, control_rate_hz=100, plant_rate_hz=300)
    assert res.scenario.plant_substeps == 3


def test_the_cli_option(capsys, tmp_path):
    code, out, err = vrs(capsys, "simulate", "exp2", "--duration", "2", "--plant-rate", "500", "--no-plots",
                         "--out", tmp_path / "run")
    assert code == 0, err
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["config"]["plant_rate_hz"] == 500.0
    code, _, err = vrs(capsys, "simulate", "exp2", "--plant-rate", "0", "--out", tmp_path / "bad")
    assert code == 2 and "--plant-rate" in err and "positive" in err


@pytest.mark.slow
@pytest.mark.parametrize("name", shipped("scenario"))
def test_the_default_mode_is_the_reference_mode_on_every_shipped_scenario(name):
    sc = load_scenario(name)
    assert sc.plant_rate_hz == REFERENCE_HZ, f"{name} declares {sc.plant_rate_hz:g} Hz"
    if not sc.is_formation:
        return  # a VRS-only scenario has no module plant
    m = _metres(compute_metrics(simulate(name)))
    m_ref = _metres(compute_metrics(simulate(name, plant_rate_hz=REFERENCE_HZ)))
    assert m.keys() == m_ref.keys()
    assert all(abs(m[k] - m_ref[k]) <= TOLERANCE_M for k in m_ref)


def test_the_choice_picks_the_lowest_rate_within_the_tolerance():
    from vrs_symbolic.campaign.plant_rate import choose_plant_rate

    choice = choose_plant_rate("exp2", duration_s=20.0, divisors=(2, 100))
    assert [d.rate_hz for d in choice.deviations] == [500.0, 10.0]
    first, coarse = choice.deviations
    assert first.within(TOLERANCE_M) and not coarse.within(TOLERANCE_M)
    assert choice.rate_hz == 500.0 and choice.reference_hz == REFERENCE_HZ
    strict = choose_plant_rate("exp2", duration_s=20.0, divisors=(2,), tolerance_m=1e-12)
    assert strict.rate_hz == REFERENCE_HZ  # nothing within: the reference mode


@pytest.mark.parametrize("kwargs,error,match", [
    (dict(tolerance_m=0.0), ValueError, "tolerance_m"),
    (dict(divisors=(1,)), ValueError, "divisors"),
    (dict(reference_hz=333.0), ValueError, "reference_hz"),
    (dict(plant_rate_hz=500.0), TypeError, "plant_rate_hz"),
])
def test_the_choice_refuses_bad_arguments(kwargs, error, match):
    from vrs_symbolic.campaign.plant_rate import choose_plant_rate

    with pytest.raises(error, match=match):
        choose_plant_rate("exp2", duration_s=1.0, **kwargs)


def test_the_choice_needs_a_module_plant():
    from vrs_symbolic.campaign.plant_rate import choose_plant_rate

    with pytest.raises(ValueError, match="no formation"):
        choose_plant_rate("fig6")
