"""The plant integration rate (issue 23 item 1): ``simulate(plant_rate_hz=)`` and ``vrs simulate --plant-rate``.

1000 Hz (100 RK4 substeps per 10 Hz period) is the reference mode. A scenario declares its plant
rate with the position tolerance it keeps of the reference mode (``plant_tolerance_m``, default
1e-6 m): the shipped scenarios declare the lowest rate that ``bench/bench_plant_rate.py``
measured within it (fig10 200 Hz, exp1 250 Hz, ...), and the closed loops with sensors, and
those that diverge, which amplify a coarser plant past it, the reference mode. The slow test
below checks every shipped scenario against a run in the reference mode.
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
def test_every_shipped_scenario_stays_within_its_tolerance_of_the_reference_mode(name):
    sc = load_scenario(name)
    assert sc.plant_tolerance_m <= TOLERANCE_M, f"{name} declares a looser tolerance than 1e-6 m"
    if not sc.is_formation or sc.plant_rate_hz == REFERENCE_HZ:
        return  # a VRS-only scenario has no module plant; at 1000 Hz the run is the reference mode
    run, ref = simulate(name), simulate(name, plant_rate_hz=REFERENCE_HZ)
    assert run.modules.X.shape == ref.modules.X.shape  # neither diverged at another instant
    position = float(np.max(np.abs(run.modules.X[..., :2] - ref.modules.X[..., :2])))
    assert position <= sc.plant_tolerance_m, f"{name} at {sc.plant_rate_hz:g} Hz: modules {position:.3g} m off"
    m, m_ref = _metres(compute_metrics(run)), _metres(compute_metrics(ref))
    assert m.keys() == m_ref.keys()
    worst = max(m_ref, key=lambda k: abs(m[k] - m_ref[k]))
    assert abs(m[worst] - m_ref[worst]) <= sc.plant_tolerance_m, (name, worst, m[worst], m_ref[worst])


def test_some_shipped_scenarios_run_below_the_reference_rate_and_the_sensor_cases_do_not():
    assert load_scenario("fig10").plant_rate_hz == 200.0
    assert load_scenario("fig10").plant_substeps == 20
    # with quantised sensors a coarser plant moves the positions past 1e-6 m; fig10-fast diverges elsewhere
    for name in ("exp1-sensors", "exp2-sensors", "exp2-sensors-biased", "fig10-fast", "fig11", "fig9"):
        assert load_scenario(name).plant_rate_hz == REFERENCE_HZ, name


@pytest.mark.parametrize("value", [0.0, -1e-6, float("nan"), float("inf")])
def test_a_bad_plant_tolerance_is_refused_naming_it(value):
    with pytest.raises(ParamError, match="plant_tolerance_m"):
        load_scenario("fig10").replace(plant_tolerance_m=value)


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


def test_the_report_names_the_runs_below_the_reference_plant_rate():
    from types import SimpleNamespace

    from vrs_symbolic.report.tables import plant_rate_note
    from vrs_symbolic.scenarios import load_scenario

    results = {n: (SimpleNamespace(scenario=load_scenario(n)), {}) for n in ("fig10", "exp1", "fig9", "fig6")}
    text = plant_rate_note(results)
    assert "`fig10` at 200 Hz (within 1e-06 m of the reference mode); `exp1` at 250 Hz" in text
    assert "fig9" not in text and "fig6" not in text  # the reference mode, and a VRS-only scenario
    only = plant_rate_note({"fig9": results["fig9"]})
    assert only.endswith("every run here is in the reference mode.")
