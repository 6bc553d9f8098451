"""Claims are checked as the paper words them: bands both ways, signed figures within a factor."""

import pytest

from vrs_symbolic.params import ParamError
from vrs_symbolic.scenarios import Claim, load_scenario


def test_between_a_figure():
    c = Claim(text="about 0.022 m", metric="m", op="between", band=[0.011, 0.044])
    assert [c.holds(x) for x in (0.0109, 0.011, 0.03, 0.044, 0.0441)] == [False, True, True, True, False]


def test_between_a_ratio_to_another_scenario():
    c = Claim(text="about 10 %", metric="m", op="between", compare_to="fig10", band=[5, 20])
    # measured / reference: 2.24 m against 0.041 m is 54.6, outside; 0.41 m is 10, inside
    assert c.holds(2.24, 0.041) is False and c.holds(0.41, 0.041) is True and c.holds(0.2, 0.041) is False
    assert c.holds(1.0, 0.0) is None  # no ratio to a zero reference
    assert c.holds(1.0, None) is None


def test_signed_figure_needs_the_sign_and_the_size():
    c = Claim(text="-0.051 m/s", metric="m", op="same_sign", value=-0.051, factor=3)
    assert c.holds(-0.0001) is False  # the right sign, but 500 times too small: no longer passes
    assert c.holds(-0.017) is True and c.holds(-0.153) is True
    assert c.holds(-0.16) is False and c.holds(0.051) is False


@pytest.mark.parametrize("kwargs", [dict(op="between"), dict(op="<=", value=1.0, band=[0, 1]),
                                    dict(op="between", band=[1, 0]), dict(op="between", band=[0, float("inf")]),
                                    dict(op="between", band=[0, 1, 2]), dict(op="same_sign", value=-1.0),
                                    dict(op="between", band=["a", 1])])
def test_bad_claims_are_refused_by_name(kwargs):
    with pytest.raises(ParamError, match="band|factor"):
        Claim(text="t", metric="m", **kwargs)


def test_no_paper_claim_is_a_bare_not_diverged_or_one_sided_figure():
    """The paper's figures are banded and its 'tracks' / 'not diverged' are tied to the formation."""
    for name in ("exp1", "exp2", "exp1-sensors", "exp2-sensors", "exp2-sensors-kf", "fig9", "fig10", "fig11"):
        for claim in load_scenario(name).claims:
            if not claim.from_paper:
                continue
            assert claim.metric != "diverged", (name, claim.text)
            if claim.compare_to is None:  # a figure of the paper: two-sided
                assert claim.op in ("between", "same_sign"), (name, claim.text)
            if claim.op == "between":
                low, high = claim.band
                assert f"{low:g}" in claim.text or f"{high:g}" in claim.text or "1/3-3" in claim.text, claim.text
