"""REPORT's software-in-the-loop section (issue 24): the generated C module controllers in the closed loop."""

import pytest

from vrs_symbolic.report.sil import sil_markdown, sil_runs


def _row(name, controller, err, deviation, diverged=False):
    return {"scenario": name, "controller": controller, "mean_pos_err_after_5s_m": err, "max_pos_err_after_5s_m": 0.3,
            "link_force_rms_n": 41.0, "diverged": diverged, "position_deviation_m": deviation,
            "mean_err_relative": None if controller == "casadi" else abs(err - 0.041) / 0.041}


def test_the_verdicts_follow_the_targets_of_issue_24():
    good = {"rows": [_row("fig10", "casadi", 0.041, 0.0), _row("fig10", "c-double", 0.041, 2e-12),
                     _row("fig10", "c-float", 0.04102, 3e-5)]}
    text = sil_markdown(good)
    assert "`fig10`: double within 1e-9 m of the CasADi loop; float within 1 % of double." in text
    assert text.count("| `fig10` |") == 3 and "| `c-float` |" in text
    # double 1e-6 m off, float 2 % off: both said plainly
    bad = {"rows": [_row("exp2", "casadi", 0.041, 0.0), _row("exp2", "c-double", 0.041, 1e-6),
                    _row("exp2", "c-float", 0.041 * 1.02, 1e-3)]}
    assert "`exp2`: double **not** within 1e-9 m of the CasADi loop; float **not** within 1 % of double." in \
        sil_markdown(bad)
    # float diverging where double converges fails the float target whatever the error says
    diverging = {"rows": [_row("exp2", "c-double", 0.041, 0.0), _row("exp2", "c-float", 0.041, None, diverged=True)]}
    assert "float **not** within 1 %" in sil_markdown(diverging)


def test_without_runs_the_section_says_why():
    assert "Not computed: no C compiler" in sil_markdown({"rows": [], "skipped": "no C compiler"})
    rows = {"rows": [_row("fig10", "c-double", 0.041, 0.0), _row("fig10", "c-float", 0.041, 1e-7)]}
    assert "On the target architecture: not run (qemu-arm not found" in sil_markdown(
        {**rows, "arm": {"rows": [], "skipped": "qemu-arm not found (Debian: qemu-user)"}})
    text = sil_markdown({**rows, "arm": {"rows": [{"precision": "float", "calls": 909, "position_deviation_m": 0.0}]}})
    assert "float: 909 calls, largest module position difference 0 m." in text


@pytest.mark.slow
def test_exp2_in_the_loop_with_the_generated_c():
    rows = {r["controller"]: r for r in sil_runs(("exp2",))["rows"]}
    assert list(rows) == ["casadi", "c-double", "c-float"]
    assert rows["casadi"]["position_deviation_m"] == 0.0
    assert rows["c-double"]["position_deviation_m"] <= 1e-9  # the same law, compiled from the same Function
    assert rows["c-float"]["mean_err_relative"] <= 0.01 and not rows["c-float"]["diverged"]
    assert 0 < rows["c-float"]["position_deviation_m"] < 0.01  # single precision does move it, a little

