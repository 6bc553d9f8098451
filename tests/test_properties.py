"""Property-based tests (hypothesis) of the input readers: any input gives a result or an error
whose message names the argument -- never another exception, never a hang.

Covered: the TOML number evaluator, waypoint CSV text, gain / formation / scenario TOML. No
deadlines (a timed assertion fails on a loaded machine, not on a defect): a hang shows as a run
that does not finish. The example counts are kept modest so that the suite stays fast.
"""

from __future__ import annotations

import io
import math
import string

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from vrs_symbolic._expr import MAX_LENGTH, number  # noqa: E402
from vrs_symbolic.formation import Formation  # noqa: E402
from vrs_symbolic.params import GainSet, ParamError  # noqa: E402
from vrs_symbolic.paths import Path, PathError  # noqa: E402
from vrs_symbolic.paths.io import parse_waypoints  # noqa: E402
from vrs_symbolic.scenarios import Scenario  # noqa: E402

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
WHERE = "file.toml key"

# ---------------------------------------------------------------------------- strategies

_atoms = st.one_of(
    st.integers(min_value=-10**6, max_value=10**6).map(str),
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
    st.sampled_from(["pi", "e", "π", "1e308", "9", "0", "0.0", "1e-320", "inf", "nan", "x", "__import__"]),
)


def _combine(children):
    return st.one_of(
        st.tuples(children, st.sampled_from(["+", "-", "*", "/", "**", "//", "%", "<", "and"]), children).map(
            lambda t: f"({t[0]}){t[1]}({t[2]})"),
        st.tuples(st.sampled_from(["-", "+", "~", "not "]), children).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(st.sampled_from(["sqrt", "sin", "cos", "exp", "abs", "print"]), children).map(
            lambda t: f"{t[0]}({t[1]})"),
    )


expressions = st.recursive(_atoms, _combine, max_leaves=25)
toml_scalars = st.one_of(
    st.integers(min_value=-10**500, max_value=10**500), st.floats(), st.booleans(),
    st.text(max_size=30), expressions, st.none(),
)
toml_values = st.recursive(toml_scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                              st.dictionaries(st.text(max_size=8), c, max_size=4)),
                           max_leaves=8)


def _clean(value):
    """Drop the ``None`` leaves (TOML has no null)."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_clean(v) for v in value if v is not None]
    return value


# ---------------------------------------------------------------------------- number evaluator


@FAST
@given(expressions)
def test_number_of_any_expression_is_a_finite_float_or_names_the_key(text):
    try:
        out = number(text, where=WHERE)
    except ValueError as exc:
        assert str(exc).startswith(WHERE + ":"), exc
        assert len(str(exc)) < 400  # the value is quoted cut, never whole
    else:
        assert isinstance(out, float) and math.isfinite(out)


@FAST
@given(st.text(max_size=3 * MAX_LENGTH))
def test_number_of_any_text(text):
    try:
        out = number(text, where=WHERE)
    except ValueError as exc:
        assert str(exc).startswith(WHERE + ":"), exc
    else:
        assert math.isfinite(out)


@FAST
@given(st.one_of(st.integers(min_value=-10**600, max_value=10**600), st.floats(), st.booleans(), st.none(),
                 st.lists(st.integers(), max_size=3)))
def test_number_of_any_toml_value(value):
    try:
        out = number(value, where=WHERE)
    except ValueError as exc:
        assert str(exc).startswith(WHERE + ":"), exc
    else:
        assert math.isfinite(out) and out == float(value)


@FAST
@given(st.integers(min_value=2, max_value=9), st.integers(min_value=1, max_value=6))
def test_towers_of_powers_fail_fast_or_agree_with_floats(base, height):
    text = "**".join([str(base)] * height)
    reference = float(base)  # evaluated right to left, in floats, as Python's ** is
    try:
        for _ in range(height - 1):
            reference = float(base) ** reference
    except OverflowError:
        reference = math.inf
    try:
        out = number(text, where=WHERE)
    except ValueError as exc:
        assert "overflows" in str(exc) and not math.isfinite(reference)
    else:
        assert out == reference


# ---------------------------------------------------------------------------- waypoint CSV

_cells = st.one_of(st.floats(width=64).map(repr), st.integers(min_value=-10**30, max_value=10**30).map(str),
                   st.sampled_from(["x", "y", "", " ", "nan", "inf", "1e400", "#", "1,5", "é"]), st.text(max_size=6))
_rows = st.tuples(st.lists(_cells, max_size=4), st.sampled_from([",", ";", " ", "\t"])).map(lambda t: t[1].join(t[0]))
csv_texts = st.lists(st.one_of(_rows, st.sampled_from(["# x_m,y_m", "x,y", ""])), max_size=12).map("\n".join)


@FAST
@given(csv_texts, st.booleans(), st.floats(min_value=1e-3, max_value=1e3))
def test_any_csv_text_gives_a_path_or_an_error_naming_the_file(text, closed, scale):
    try:
        path = Path.from_csv(io.StringIO(text), closed=closed, scale=scale)
    except PathError as exc:
        message = str(exc)
        assert message.startswith("<stream>") or message.startswith(("xy", "ds", "scale")), message
        assert len(message) < 1000
    else:
        assert path.length > 0 and math.isfinite(path.length)
        assert path.n >= 2


@FAST
@given(st.lists(st.tuples(st.floats(min_value=-1e6, max_value=1e6), st.floats(min_value=-1e6, max_value=1e6)),
                min_size=2, max_size=8))
def test_numeric_csv_rows_read_back_exactly(rows):
    text = "\n".join(f"{x!r},{y!r}" for x, y in rows)
    assert parse_waypoints(text, "f.csv") == [(float(x), float(y)) for x, y in rows]


# ---------------------------------------------------------------------------- gain / formation / scenario TOML

_gain_keys = st.sampled_from(["K_x", "K_y", "gamma", "v_max", "v_min", "L_min", "m", "tau_max", "mass_scale", "x"])
gain_tables = st.dictionaries(
    st.sampled_from(["pursuit", "module", "admittance", "model", "plant", "provenance", "extra"]),
    st.one_of(st.dictionaries(_gain_keys, toml_scalars, max_size=4), toml_scalars), max_size=4).map(_clean)


@settings(FAST, derandomize=True)
@given(gain_tables)
# [provenance] is a record, not gains: a tuned file keeps objective_initial_gains_exact = inf
# (the initial gains diverged) and must load; only the numeric blocks must be finite
@example({"provenance": {"K_x": math.inf}})
@example({"provenance": {"objective": math.nan}, "module": {"K_x": 2.0}})
@example({"module": {"K_x": math.inf}})  # refused: the random draws seldom put inf on a real gain
@example({"model": {"m": math.nan}})
def test_any_gain_table_gives_a_gain_set_or_names_the_file(data):
    try:
        gs = GainSet.from_dict(data, source="g.toml")
    except ParamError as exc:
        assert str(exc).startswith("g.toml"), exc
    else:
        assert all(math.isfinite(v) for name, block in gs.to_dict().items()
                   if isinstance(block, dict) and name != "provenance"
                   for v in block.values() if isinstance(v, float))
        assert repr(gs.provenance) == repr(data.get("provenance", {}))  # kept as written (nan, inf too)


_slot = st.dictionaries(st.sampled_from(["name", "l", "theta", "phi"]),
                        st.one_of(toml_scalars, st.sampled_from(["vrs", "a,b", "a\nb", "tip"])), max_size=4)
formation_tables = st.fixed_dictionaries(
    {}, optional={"name": toml_scalars, "description": toml_scalars, "slot": st.one_of(st.lists(_slot, max_size=4),
                                                                                       toml_scalars),
                  "slots": toml_scalars}).map(_clean)


@FAST
@given(formation_tables)
def test_any_formation_table_gives_a_formation_or_names_the_file(data):
    try:
        fm = Formation.from_dict(data, source="f.toml")
    except ParamError as exc:
        assert str(exc).startswith(("f.toml", "formation ")), exc
    else:
        assert fm.n_modules >= 1 and all(math.isfinite(v) for v in fm.l + fm.theta)


_scenario_keys = st.sampled_from(["duration_s", "control_rate_hz", "plant_rate_hz", "vrs_substeps", "divergence_bound_m",
                                  "controller", "gains", "title", "bogus"])
scenario_tables = st.fixed_dictionaries(
    {"path": st.just({"kind": "line", "length": 20.0})},
    optional={
        "vrs": st.dictionaries(st.sampled_from(["initial_pose", "initial_speed", "lookahead", "x"]), toml_values,
                               max_size=3),
        "noise": st.dictionaries(st.sampled_from(["seed", "speed_uniform_mps", "sed"]), toml_scalars, max_size=2),
        "modules": st.dictionaries(st.sampled_from(["initial_poses", "initial_pose"]), toml_values, max_size=1),
        "ground": st.dictionaries(st.sampled_from(["stick_slip_amplitude", "stick_slip_hold_s", "model", "mean"]), toml_scalars,
                                  max_size=2),
        "overrides": toml_values,
        "claims": toml_values,
    }).flatmap(lambda base: st.dictionaries(_scenario_keys, toml_scalars, max_size=3).map(
        lambda top: _clean({**top, **base})))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_tables)
def test_any_scenario_table_gives_a_scenario_or_names_it(data):
    try:
        sc = Scenario.from_dict(data, source="s.toml")
    except ParamError as exc:
        assert str(exc).startswith("scenario "), exc
    else:
        assert sc.duration_s > 0 and sc.control_rate_hz > 0 and isinstance(sc.seed, int)


_toml_text = st.text(alphabet=string.printable + "π\x00é", max_size=300)


@FAST
@given(_toml_text)
def test_any_gain_file_text(tmp_path_factory, text):
    from vrs_symbolic.params import load_gains

    path = tmp_path_factory.mktemp("g") / "g.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_gains(path)
    except ParamError as exc:
        assert str(path) in str(exc), exc


@pytest.mark.slow
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(csv_texts)
def test_any_csv_through_the_cli(tmp_path_factory, text):
    """The whole ``vrs simulate --path`` for random files: exit 0, or 2 with one line (never a traceback)."""
    import contextlib

    from vrs_symbolic.cli import main

    folder = tmp_path_factory.mktemp("csv")
    csv = folder / "p.csv"
    csv.write_text(text, encoding="utf-8")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["simulate", "fig6", "--path", str(csv), "--duration", "3", "--no-plots",
                     "--out", str(folder / "o")])
    assert code in (0, 2), err.getvalue()
    if code == 2:
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        assert len(lines) == 1 and "p.csv" in lines[0]

