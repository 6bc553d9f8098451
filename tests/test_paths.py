"""Tests of vrs_symbolic.paths against closed forms and independent quadrature references."""

from __future__ import annotations

import math
import pickle
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from vrs_symbolic.paths import PATH_KINDS, Path, PathError, menger_curvature
from vrs_symbolic.paths import builders as path_builders
from vrs_symbolic.paths import geometry as path_geometry
from vrs_symbolic.paths import io as path_io

DATA = FsPath(__file__).parent / "data"


# ----------------------------------------------------------------------------- helpers
def circle(R, ds=0.25, center=(0.0, 0.0), **kw):
    return Path.from_spec({"kind": "circle", "radius": R, "center": list(center), "ds": ds, **kw})


def dist_to_circle(q, center, R):
    return abs(math.hypot(q[0] - center[0], q[1] - center[1]) - R)


def fig8_speed(t, A=50.0, a=0.05, B=20.0, b=0.1):
    return math.hypot(A * a * math.cos(a * t), B * b * math.cos(b * t))


def fig8_point(t, A=50.0, a=0.05, B=20.0, b=0.1):
    return np.array([A * math.sin(a * t), B * math.sin(b * t)])


def fig8_normal(t, A=50.0, a=0.05, B=20.0, b=0.1):
    v = np.array([A * a * math.cos(a * t), B * b * math.cos(b * t)])
    v /= np.linalg.norm(v)
    return np.array([-v[1], v[0]])  # left normal


def write(tmp_path, text, name="wp.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


# ----------------------------------------------------------------------------- Menger curvature
@pytest.mark.parametrize("R", [0.5, 3.0, 10.0, 100.0, 1000.0])
@pytest.mark.parametrize("h", [0.05, 0.5, 1.3])
def test_menger_of_exact_circle_samples_is_inverse_radius(R, h):
    c = np.array([3.0, -7.0])
    for th0 in (0.0, 1.1, -2.5):
        th = th0 + np.arange(3) * h / R
        a, b, cc = (c + R * np.array([math.cos(x), math.sin(x)]) for x in th)
        assert menger_curvature(a, b, cc) == pytest.approx(1.0 / R, rel=1e-6)


def test_menger_collinear_and_degenerate_is_zero():
    assert menger_curvature([0, 0], [1, 1], [2, 2]) == 0.0
    assert menger_curvature([0.1, 0.3], [0.1 + 0.7 * 3, 0.3 + 0.7 * 5], [0.1 + 1.9 * 3, 0.3 + 1.9 * 5]) == 0.0
    assert menger_curvature([1, 1], [1, 1], [2, 5]) == 0.0
    # known triangle: right triangle with legs 3, 4 -> circumradius 5/2
    assert menger_curvature([0, 0], [3, 0], [0, 4]) == pytest.approx(2.0 / 5.0, rel=1e-12)


@pytest.mark.parametrize("R", [5.0, 20.0, 50.0])
@pytest.mark.parametrize("spacing", [0.25, 0.5, 1.0, 2.0])
def test_curvature_ahead_on_circle_path(R, spacing):
    C = circle(R, ds=0.25)
    # samples of the circle path are exact circle points: triples of samples give 1/R
    # (away from the shorter closing segment)
    for k in (0, 7, 100, len(C.s) - 1 - round(2 * spacing / 0.25)):
        assert C.curvature_ahead(C.s[k], spacing=spacing) == pytest.approx(1.0 / R, rel=1e-6)


def test_curvature_ahead_default_spacing_and_generic_s():
    R = 25.0 / math.pi  # half circle of length 25 m: a whole number of ds = 0.25 spacings
    arc = Path.from_spec({"kind": "circle", "radius": R, "laps": 0.5, "ds": 0.25})
    assert not arc.closed and arc.length == pytest.approx(25.0)
    # chord points (not samples) at the same fraction of their chords: same sag ds^2/(8R)
    for s in np.linspace(0.0, arc.length - 1.0, 41):
        assert arc.curvature_ahead(s) == pytest.approx(1.0 / R, rel=1e-3)
    # the triple is shifted back to fit at the end of an open path
    assert arc.curvature_ahead(arc.length) == pytest.approx(1.0 / R, rel=1e-6)
    assert arc.curvature_ahead(arc.length + 50.0) == pytest.approx(1.0 / R, rel=1e-6)


def test_curvature_ahead_straight_line_is_zero():
    line = Path.from_spec({"kind": "line", "start": [1.0, 2.0], "heading": 0.3, "length": 30.0})
    for s in (0.0, 3.3, 29.9, 30.0):
        assert line.curvature_ahead(s) == pytest.approx(0.0, abs=1e-9)
    short = Path.from_waypoints([[0, 0], [0.2, 0]], ds=0.05)
    assert short.curvature_ahead(0.0) == pytest.approx(0.0, abs=1e-12)


def test_curvature_ahead_bad_spacing():
    C = circle(10.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(PathError, match="spacing"):
            C.curvature_ahead(0.0, spacing=bad)


# ----------------------------------------------------------------------------- look-ahead point
@pytest.mark.parametrize("r_off", [0.0, 0.3, -0.8, 2.0])
@pytest.mark.parametrize("L_d", [1.0, 3.7, 8.0])
def test_lookahead_on_circle_matches_circle_intersection(r_off, L_d):
    R, ds, c = 20.0, 0.1, np.array([2.0, -1.0])
    C = circle(R, ds=ds, center=c)
    for phi in (0.05, 1.0, 2.9, 5.5):
        r = R + r_off
        p = c + r * np.array([math.cos(phi), math.sin(phi)])
        s_proj, d, _ = C.project(p)
        q, s_t = C.lookahead_point(p, s_proj, L_d)
        if abs(r_off) >= L_d:  # no intersection: documented fallback s_proj + L_d
            assert s_t == pytest.approx(s_proj + L_d)
            np.testing.assert_allclose(q, C.point_at(s_proj + L_d))
            continue
        assert abs(np.linalg.norm(q - p) - L_d) < 1e-9
        assert dist_to_circle(q, c, R) < 1e-3
        # analytic: the first intersection ahead (ccw) of the circle |x - c| = R with |x - p| = L_d
        delta = math.acos((R * R + r * r - L_d * L_d) / (2 * R * r))
        assert s_t == pytest.approx(R * (phi + delta), abs=2e-3)
        assert s_t >= s_proj
        # interpolated inside a segment, not snapped to a sample
        assert np.min(np.linalg.norm(C.points - q, axis=1)) > 1e-7


@pytest.mark.parametrize("y_off", [0.0, 0.5, -1.9])
def test_lookahead_on_line_is_exact(y_off):
    heading, x0 = 0.4, np.array([1.0, 2.0])
    e = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-e[1], e[0]])
    line = Path.from_spec({"kind": "line", "start": x0.tolist(), "heading": heading, "length": 50.0, "ds": 0.25})
    L_d = 2.0
    for along in (0.0, 3.1, 17.05):
        p = x0 + along * e + y_off * n
        q, s_t = line.lookahead_point(p, along, L_d)
        assert s_t == pytest.approx(along + math.sqrt(L_d**2 - y_off**2), abs=1e-9)
        assert np.allclose(q, x0 + s_t * e, atol=1e-9)
        assert abs(np.linalg.norm(q - p) - L_d) < 1e-9


def test_lookahead_fallback_when_far_from_path():
    line = Path.from_spec({"kind": "line", "length": 50.0})
    q, s_t = line.lookahead_point([10.0, 6.0], 10.0, 4.0)  # 6 m off, L_d = 4 m: no intersection
    assert s_t == pytest.approx(14.0)
    assert np.allclose(q, [14.0, 0.0])


def test_lookahead_entry_point_when_outside():
    # p 3 m off a line, L_d = 5: the path enters the circle 4 m behind and exits 4 m ahead;
    # the first point ahead of s_proj = 0 at distance 5 is the entry at x = 6 (p at x = 10)
    line = Path.from_spec({"kind": "line", "length": 50.0})
    q, s_t = line.lookahead_point([10.0, 3.0], 0.0, 5.0)
    assert s_t == pytest.approx(6.0, abs=1e-9)
    assert np.allclose(q, [6.0, 0.0], atol=1e-9)


def test_lookahead_open_path_end():
    line = Path.from_spec({"kind": "line", "length": 20.0})
    q, s_t = line.lookahead_point([18.5, 0.2], 18.5, 3.0)
    assert s_t == 20.0
    assert np.allclose(q, [20.0, 0.0])
    q, s_t = line.lookahead_point([25.0, 0.0], 30.0, 3.0)  # beyond the end
    assert s_t == 20.0


def test_lookahead_closed_path_is_unwrapped():
    R = 10.0
    C = circle(R, ds=0.1)
    L = C.length
    phi = -0.1  # just before the end of the first lap
    p = np.array([R * math.cos(phi), R * math.sin(phi)])
    s_proj = L + R * phi
    q, s_t = C.lookahead_point(p, s_proj, 2.0)
    delta = math.acos(1 - 2.0**2 / (2 * R * R))
    assert s_t == pytest.approx(L + R * (phi + delta), abs=2e-3)
    assert s_t > L
    q2, s_t2 = C.lookahead_point(p, s_proj + 3 * L, 2.0)  # lap 4
    assert s_t2 == pytest.approx(s_t + 3 * L, abs=1e-9)
    assert np.allclose(q2, q, atol=1e-9)


def test_lookahead_closed_path_inside_the_circle_falls_back():
    C = circle(2.0, ds=0.1)  # the whole loop is within L_d = 5 of its centre
    q, s_t = C.lookahead_point([0.0, 0.0], 1.0, 5.0)
    assert s_t == pytest.approx(6.0)
    np.testing.assert_allclose(q, C.point_at(6.0))


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "2", None, True])
def test_lookahead_bad_distance(bad):
    C = circle(10.0)
    with pytest.raises(PathError, match="L_d"):
        C.lookahead_point([10.0, 0.0], 0.0, bad)


def test_lookahead_bad_point():
    C = circle(10.0)
    with pytest.raises(PathError, match="p"):
        C.lookahead_point([float("nan"), 0.0], 0.0, 1.0)
    with pytest.raises(PathError, match="s_proj"):
        C.lookahead_point([10.0, 0.0], float("nan"), 1.0)


# ----------------------------------------------------------------------------- projection
def test_project_line_foot_and_sign():
    heading, x0 = -0.7, np.array([-3.0, 4.0])
    e = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-e[1], e[0]])  # left
    line = Path.from_spec({"kind": "line", "start": x0.tolist(), "heading": heading, "length": 40.0})
    rng = np.random.default_rng(1)
    for along, off in zip(rng.uniform(0, 40, 50), rng.uniform(-3, 3, 50)):
        p = x0 + along * e + off * n
        s, d, ct = line.project(p)
        assert s == pytest.approx(along, abs=1e-9)
        assert d == pytest.approx(abs(off), abs=1e-9)
        assert ct == pytest.approx(off, abs=1e-9)
        s2, d2, ct2 = line.project(p, s_prev=max(along - 1.0, 0.0))
        assert (s2, d2, ct2) == pytest.approx((s, d, ct), abs=1e-12)
    # beyond the ends: clamped to the end points
    s, d, _ = line.project(x0 - 2.0 * e)
    assert s == 0.0 and d == pytest.approx(2.0)
    s, d, _ = line.project(x0 + 45.0 * e)
    assert s == pytest.approx(40.0) and d == pytest.approx(5.0)


@pytest.mark.parametrize("ccw", [True, False])
def test_project_circle_foot_and_sign(ccw):
    R, c = 15.0, np.array([1.0, 1.0])
    C = circle(R, ds=0.05, center=c, ccw=ccw)
    for phi in np.linspace(0.01, 2 * math.pi - 0.01, 17):
        for r in (R - 1.0, R, R + 2.5):
            p = c + r * np.array([math.cos(phi), math.sin(phi)])
            s, d, ct = C.project(p)
            s_exact = R * phi if ccw else R * (2 * math.pi - phi)
            # on a polyline the normal of an off-path point is that of a chord: arc-length
            # error up to about ds |r - R| / (2 R)
            assert s == pytest.approx(s_exact, abs=1e-6 + 0.05 * abs(r - R) / (2 * R))
            assert d == pytest.approx(abs(r - R), abs=1e-4)
            inside_is_left = 1.0 if ccw else -1.0
            if r != R:
                assert ct == pytest.approx(inside_is_left * (R - r), abs=1e-4)


def test_project_window_never_moves_back_more_than_window_back():
    line = Path.from_spec({"kind": "line", "length": 100.0})
    s, d, _ = line.project([0.0, 0.0], s_prev=50.0, window_back=2.0)
    assert s == pytest.approx(48.0)
    assert d == pytest.approx(48.0)
    s, _, _ = line.project([90.0, 0.0], s_prev=50.0, window_ahead=5.0)
    assert s == pytest.approx(55.0)


def test_project_argument_errors():
    C = circle(10.0)
    with pytest.raises(PathError, match="p"):
        C.project([1.0, float("inf")])
    with pytest.raises(PathError, match="p"):
        C.project([1.0, 2.0, 3.0])
    with pytest.raises(PathError, match="s_prev"):
        C.project([1.0, 2.0], s_prev=float("nan"))
    with pytest.raises(PathError, match="window_back"):
        C.project([1.0, 2.0], s_prev=0.0, window_back=-1.0)
    with pytest.raises(PathError, match="window_ahead"):
        C.project([1.0, 2.0], s_prev=0.0, window_ahead=0.0)


def test_figure_eight_monotone_progress_through_the_crossing():
    P = Path.from_spec({"kind": "figure_eight"})
    assert P.closed
    T = 2 * math.pi / 0.05
    L_exact = quad(fig8_speed, 0.0, T, limit=200)[0]
    assert P.length == pytest.approx(L_exact, rel=1e-6)

    t0 = 1.0
    ts = np.arange(t0, T + 40.0, 0.1)  # through the centre at t = T/2 and t = T, into lap 2
    pieces = [quad(fig8_speed, 0.0, t0)[0]] + [quad(fig8_speed, a, b)[0] for a, b in zip(ts[:-1], ts[1:])]
    S_exact = np.cumsum(pieces)
    s_prev = None
    got = []
    for t in ts:
        p = fig8_point(t) + 0.5 * math.sin(0.3 * t) * fig8_normal(t)  # weave around the path
        s_prev, d, ct = P.project(p, s_prev)
        got.append(s_prev)
        assert d < 0.5 + 1e-3
    got = np.array(got)
    assert np.all(np.diff(got) >= 0.0)
    np.testing.assert_allclose(got, S_exact, atol=5e-3)
    assert got[-1] > P.length  # unwrapped into the second lap

    # near the centre a point on the other branch (through t = 0, tangent (2.5, 2)) is
    # found there by a global search, but the windowed search keeps the current branch
    # (through t = T/2, tangent (-2.5, 2))
    e_other = np.array([2.5, 2.0]) / math.hypot(2.5, 2.0)
    p = 0.4 * e_other
    s_glob, d_glob, _ = P.project(p)
    assert min(s_glob, P.length - s_glob) < 1.0 and d_glob < 1e-2
    s_win, d_win, _ = P.project(p, s_prev=P.length / 2 - 0.5)
    assert s_win == pytest.approx(P.length / 2, abs=0.5)
    assert d_win == pytest.approx(0.4 * math.sin(2 * math.atan2(2.0, 2.5)), rel=1e-2)


def test_closed_circle_progress_unwrapped():
    R = 4.0
    C = circle(R, ds=0.1)
    th = np.arange(0.0, 2.5 * 2 * math.pi, 0.05)
    s_prev = None
    out = []
    for x in th:
        s_prev, d, _ = C.project([R * math.cos(x), R * math.sin(x)], s_prev)
        out.append(s_prev)
        assert d < 1e-3
    out = np.array(out)
    assert np.all(np.diff(out) > 0.0)
    np.testing.assert_allclose(out, R * th, atol=1e-3)
    assert out[-1] > 2 * C.length
    np.testing.assert_allclose(C.point_at(out[-1]), [R * math.cos(th[-1]), R * math.sin(th[-1])], atol=1e-3)


# ----------------------------------------------------------------------------- arc length and resampling
def paper32_speed(t):
    dy = 0.5 * math.sin(t / 10.0) + (t / 20.0) * math.cos(t / 10.0)
    return math.hypot(1.0, dy)


@pytest.mark.parametrize("t_end", [60.0, 150.0])
def test_paper32_length_and_shape(t_end):
    P = Path.from_spec({"kind": "paper32", "t_end": t_end, "ds": 0.25})
    L_ref = quad(paper32_speed, 0.0, t_end, limit=200)[0]
    assert P.length == pytest.approx(L_ref, rel=1e-4)
    assert not P.closed
    # the samples lie on the curve y = (x/2) sin(x/10) (x = t)
    x, y = P.points.T
    assert np.max(np.abs(y - 0.5 * x * np.sin(x / 10.0))) < 1e-3
    # uniform arc-length spacing, last one shorter
    steps = np.diff(P.s)
    assert np.allclose(steps[:-1], 0.25)
    assert 0.0 < steps[-1] <= 0.25 + 1e-12
    assert P.s[0] == 0.0 and P.s[-1] == P.length
    # arc length along the curve of sample k matches quadrature
    for k in (40, 200, len(P.s) // 2):
        t_k = P.points[k, 0]
        assert P.s[k] == pytest.approx(quad(paper32_speed, 0.0, t_k, limit=200)[0], abs=1e-3)


@pytest.mark.parametrize("R", [1.0, 7.5, 40.0])
def test_circle_length_and_samples(R):
    C = circle(R, ds=0.25)
    assert C.length == pytest.approx(2 * math.pi * R, rel=1e-12)
    assert C.closed
    assert np.max(np.abs(np.hypot(*C.points.T) - R)) < 1e-12
    assert np.linalg.norm(C.points[-1] - C.points[0]) > 0  # no duplicated end point
    assert C.length - C.s[-1] <= 0.25 + 1e-12


def test_circle_from_waypoints_dense_polyline_length():
    th = np.linspace(0, 2 * math.pi, 20001)
    R = 12.0
    P = Path.from_waypoints(np.column_stack([R * np.cos(th), R * np.sin(th)]), closed=True, ds=0.3)
    assert P.length == pytest.approx(2 * math.pi * R, rel=1e-6)
    assert np.max(np.abs(np.hypot(*P.points.T) - R)) < 1e-5


def test_lemniscate_length():
    a = 20.0

    def speed(t):  # |r'(t)| = a / sqrt(1 + sin^2 t) for this parametrisation
        return a / math.sqrt(1.0 + math.sin(t) ** 2)

    P = Path.from_spec({"kind": "lemniscate", "a": a})
    assert P.closed
    # the lemniscate of Bernoulli with half-width a has perimeter 2 varpi a,
    # varpi = 2.622057554292119... (the lemniscate constant)
    assert P.length == pytest.approx(2 * 2.622057554292119 * a, rel=1e-5)
    assert P.length == pytest.approx(quad(speed, 0, 2 * math.pi, limit=200)[0], rel=1e-5)


def test_from_parametric_validation():
    with pytest.raises(PathError, match="fx"):
        Path.from_parametric(None, np.sin, 0, 1)
    with pytest.raises(PathError, match="t1"):
        Path.from_parametric(np.cos, np.sin, 1.0, 1.0)
    with pytest.raises(PathError, match="fy"):
        Path.from_parametric(lambda t: t, lambda t: np.where(t > 0.5, np.nan, t), 0.0, 1.0)
    P = Path.from_parametric(lambda t: t, lambda t: 0.0, 0.0, 3.0, ds=1.0)  # scalar output broadcasts
    assert P.length == pytest.approx(3.0)


# ----------------------------------------------------------------------------- queries
def test_point_tangent_heading_remaining():
    line = Path.from_spec({"kind": "line", "start": [1.0, 1.0], "heading": math.pi / 2, "length": 10.0})
    np.testing.assert_allclose(line.point_at(2.5), [1.0, 3.5], atol=1e-12)
    np.testing.assert_allclose(line.point_at(-3.0), [1.0, 1.0], atol=1e-12)  # clamped
    np.testing.assert_allclose(line.point_at(99.0), [1.0, 11.0], atol=1e-12)
    np.testing.assert_allclose(line.tangent_at(4.0), [0.0, 1.0], atol=1e-12)
    assert line.heading_at(10.0) == pytest.approx(math.pi / 2)
    assert line.remaining(3.0) == pytest.approx(7.0)
    assert line.remaining(12.0) == 0.0
    np.testing.assert_allclose(line.point_at([0.0, 5.0, 10.0]), [[1, 1], [1, 6], [1, 11]], atol=1e-12)
    with pytest.raises(PathError, match="s"):
        line.point_at(float("nan"))

    C = circle(5.0, ds=0.1)
    assert C.remaining(3.0) == math.inf
    np.testing.assert_allclose(C.point_at(1.3 + 3 * C.length), C.point_at(1.3), atol=1e-9)
    np.testing.assert_allclose(C.point_at(-1.3), C.point_at(C.length - 1.3), atol=1e-9)
    # heading of a ccw circle at angle th is th + pi/2 (chord direction: +ds/(2R))
    for s in (0.0, 3.0, 20.0):
        th = s / 5.0
        h = C.heading_at(s)
        assert math.cos(h - (th + math.pi / 2)) == pytest.approx(1.0, abs=1e-3)
    pts = C.sample(50)
    assert pts.shape == (50, 2)
    np.testing.assert_allclose(pts[0], pts[-1])
    with pytest.raises(PathError, match="n"):
        C.sample(1)


def test_arrays_are_read_only_and_pickle():
    C = circle(5.0)
    with pytest.raises(ValueError):
        C.points[0, 0] = 1.0
    with pytest.raises(AttributeError):
        C.length = 3.0
    C2 = pickle.loads(pickle.dumps(C))
    assert C2.length == C.length and C2.closed and np.array_equal(C2.points, C.points)


def test_save_csv_roundtrip(tmp_path):
    P = Path.from_spec({"kind": "paper32", "t_end": 30.0, "ds": 0.5})
    f = tmp_path / "sub" / "p.csv"
    P.save_csv(f)
    Q = Path.from_csv(f, ds=0.5)
    assert Q.length == pytest.approx(P.length, rel=1e-3)  # polyline of the samples
    np.testing.assert_allclose(Q.points[0], P.points[0])
    np.testing.assert_allclose(Q.points[-1], P.points[-1])
    assert [x.name for x in f.parent.iterdir()] == ["p.csv"]  # no temp file left behind


def test_resampled():
    C = circle(10.0, ds=0.25)
    D = C.resampled(0.1)
    assert D.ds == 0.1 and D.closed
    assert D.length == pytest.approx(C.length, rel=1e-4)


# ----------------------------------------------------------------------------- CSV loader
def test_csv_racetrack_database_format_fixture():
    f = DATA / "racetrack_stadium.csv"
    assert f.read_text().splitlines()[0] == "# x_m,y_m,w_tr_right_m,w_tr_left_m"
    rows = np.loadtxt(f, delimiter=",", comments="#")[:, :2]
    perim_open = np.hypot(*np.diff(rows, axis=0).T).sum()
    perim_closed = perim_open + np.hypot(*(rows[0] - rows[-1]))
    P = Path.from_csv(f, closed=True, ds=0.5)
    assert P.closed and P.name == "racetrack_stadium"
    assert P.length == pytest.approx(perim_closed, rel=1e-12)
    assert P.length == pytest.approx(2 * 40.0 + 2 * math.pi * 10.0, rel=1e-2)  # the stadium
    Q = Path.from_csv(f, ds=0.5)
    assert not Q.closed and Q.length == pytest.approx(perim_open, rel=1e-12)
    R = Path.from_spec({"kind": "csv", "file": f.name, "closed": True, "scale": 2.0}, base_dir=DATA)
    assert R.closed and R.length == pytest.approx(2 * perim_closed, rel=1e-12)


def test_csv_racetrack_format_inline(tmp_path):
    text = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n-0.31,0.01,7.5,7.5\n3.69,0.01,7.5,7.5\n3.69,3.01,7.5,7.5\n"
    f = write(tmp_path, text)
    P = Path.from_csv(f, ds=0.1)
    assert P.length == pytest.approx(7.0)
    np.testing.assert_allclose(P.points[0], [-0.31, 0.01])


@pytest.mark.parametrize(
    "text",
    [
        "x,y\n0,0\n3,0\n3,4\n",
        "x_m;y_m\n0;0\n3;0\n3;4\n",
        "# comment\n\nx y\n0 0\n\n3 0\n# mid comment\n3 4\n",
        "\ufeffx,y,label\n0,0,a\n3,0,b\n3,4,c\n",
        "0,0,\n3,0,\n3,4,\n",
    ],
)
def test_csv_headers_delimiters(tmp_path, text):
    P = Path.from_csv(write(tmp_path, text), ds=0.5)
    assert P.length == pytest.approx(7.0)


def test_csv_non_numeric_row_after_data(tmp_path):
    f = write(tmp_path, "x,y\n0,0\n1,0\n\noops,here\n2,0\n")
    with pytest.raises(PathError, match="line 5") as ei:
        Path.from_csv(f)
    assert "oops,here" in str(ei.value) and str(f) in str(ei.value)


def test_csv_two_header_lines(tmp_path):
    with pytest.raises(PathError, match="line 2"):
        Path.from_csv(write(tmp_path, "x,y\nunits,m\n0,0\n1,0\n"))


def test_csv_one_column(tmp_path):
    with pytest.raises(PathError, match="2 columns"):
        Path.from_csv(write(tmp_path, "x\n0\n1\n2\n"))


@pytest.mark.parametrize("val", ["nan", "inf", "-inf"])
def test_csv_nan_inf(tmp_path, val):
    with pytest.raises(PathError, match="line 3"):
        Path.from_csv(write(tmp_path, f"x,y\n0,0\n{val},1\n2,2\n"))


def test_csv_too_few_points_and_zero_length(tmp_path):
    with pytest.raises(PathError, match="two distinct"):
        Path.from_csv(write(tmp_path, "x,y\n1,2\n"))
    with pytest.raises(PathError, match="zero length"):
        Path.from_csv(write(tmp_path, "x,y\n1,2\n1,2\n1,2\n"))
    with pytest.raises(PathError, match="no waypoint rows"):
        Path.from_csv(write(tmp_path, "# only a comment\n"))


def test_csv_missing_file(tmp_path):
    missing = tmp_path / "nope.csv"
    with pytest.raises(PathError, match="nope.csv"):
        Path.from_csv(missing)


def test_csv_scale_and_closed(tmp_path):
    f = write(tmp_path, "x,y\n0,0\n1,0\n1,1\n0,1\n")
    P = Path.from_csv(f, ds=0.1)
    assert P.length == pytest.approx(3.0)
    assert Path.from_csv(f, ds=0.1, scale=2.0).length == pytest.approx(6.0)
    Q = Path.from_csv(f, ds=0.1, closed=True)
    assert Q.closed and Q.length == pytest.approx(4.0)
    np.testing.assert_allclose(Q.point_at(3.5), [0.0, 0.5], atol=1e-12)  # on the closing segment
    with pytest.raises(PathError, match="scale"):
        Path.from_csv(f, scale=0.0)


# ----------------------------------------------------------------------------- from_waypoints errors
def test_from_waypoints_errors():
    with pytest.raises(PathError, match=r"xy\[1\]"):
        Path.from_waypoints([[0, 0], [np.nan, 1], [2, 2]])
    with pytest.raises(PathError, match=r"xy\[2\]"):
        Path.from_waypoints([[0, 0], [1, 1], [np.inf, 2]])
    with pytest.raises(PathError, match="two distinct"):
        Path.from_waypoints([[0, 0]])
    with pytest.raises(PathError, match="zero length"):
        Path.from_waypoints([[1, 1], [1, 1]])
    with pytest.raises(PathError, match="shape"):
        Path.from_waypoints([1, 2, 3])
    for bad in (0.0, -0.1, float("nan"), float("inf")):
        with pytest.raises(PathError, match="ds"):
            Path.from_waypoints([[0, 0], [1, 0]], ds=bad)
    with pytest.raises(PathError, match="scale"):
        Path.from_waypoints([[0, 0], [1, 0]], scale=-1.0)
    with pytest.raises(PathError, match="ds"):
        Path.from_waypoints([[0, 0], [1, 0], [0, 1]], closed=True, ds=2.0)


def test_from_waypoints_dedupes_and_closes():
    P = Path.from_waypoints([[0, 0], [0, 0], [2, 0], [2, 0], [2, 2], [0, 0]], closed=True, ds=0.5)
    assert P.length == pytest.approx(4.0 + 2 * math.sqrt(2))
    assert not np.allclose(P.points[-1], P.points[0])
    Q = Path.from_waypoints([[0, 0], [1, 0]], ds=0.3)
    np.testing.assert_allclose(Q.s, [0.0, 0.3, 0.6, 0.9, 1.0])


# ----------------------------------------------------------------------------- from_spec
def test_from_spec_every_kind_builds(tmp_path):
    (tmp_path / "track.csv").write_text("x,y\n0,0\n10,0\n10,10\n")
    specs = {
        "paper32": {"kind": "paper32", "t_end": 50.0},
        "figure_eight": {"kind": "figure_eight"},
        "line": {"kind": "line", "length": 12.0},
        "circle": {"kind": "circle", "radius": 3.0},
        "lemniscate": {"kind": "lemniscate"},
        "csv": {"kind": "csv", "file": "track.csv", "scale": 0.5, "closed": True},
    }
    assert set(specs) == set(PATH_KINDS)
    for spec in specs.values():
        P = Path.from_spec(spec, base_dir=tmp_path)
        assert isinstance(P, Path) and P.length > 0
    assert Path.from_spec(specs["csv"], base_dir=tmp_path).length == pytest.approx(0.5 * (20 + math.sqrt(200)))
    assert Path.from_spec(specs["line"]).length == 12.0
    assert Path.from_spec({"kind": "line", "length": 12.0, "ds": 0.5, "name": "L"}).name == "L"


def test_from_spec_figure_eight_closed_only_for_full_period():
    assert Path.from_spec({"kind": "figure_eight"}).closed
    assert Path.from_spec({"kind": "figure_eight", "t_end": 2 * math.pi / 0.05 * 2}).closed
    half = Path.from_spec({"kind": "figure_eight", "t_end": math.pi / 0.05})
    assert not half.closed
    assert not Path.from_spec({"kind": "figure_eight", "t_end": 100.0}).closed
    P = Path.from_spec({"kind": "figure_eight", "A": 10.0, "a": 0.2, "B": 5.0, "b": 0.4})
    assert P.closed
    L_ref = quad(lambda t: fig8_speed(t, 10.0, 0.2, 5.0, 0.4), 0, 2 * math.pi / 0.2, limit=200)[0]
    assert P.length == pytest.approx(L_ref, rel=1e-5)


def test_from_spec_circle_options():
    cw = Path.from_spec(
        {"kind": "circle", "radius": 2.0, "center": [1.0, 1.0], "start_angle": math.pi / 2, "ccw": False}
    )
    np.testing.assert_allclose(cw.points[0], [1.0, 3.0], atol=1e-12)
    np.testing.assert_allclose(cw.tangent_at(0.0), [1.0, 0.0], atol=0.1)  # clockwise from the top
    two = Path.from_spec({"kind": "circle", "radius": 2.0, "laps": 2})
    assert two.closed and two.length == pytest.approx(8 * math.pi)
    quarter = Path.from_spec({"kind": "circle", "radius": 2.0, "laps": 0.25})
    assert not quarter.closed and quarter.length == pytest.approx(math.pi)
    np.testing.assert_allclose(quarter.point_at(quarter.length), [0.0, 2.0], atol=1e-12)


def test_from_spec_errors(tmp_path):
    with pytest.raises(PathError) as ei:
        Path.from_spec({"kind": "spiral"})
    for k in PATH_KINDS:
        assert k in str(ei.value)
    with pytest.raises(PathError, match="'kind'"):
        Path.from_spec({"radius": 3.0})
    for spec, key in [
        ({"kind": "paper32"}, "t_end"),
        ({"kind": "line"}, "length"),
        ({"kind": "circle"}, "radius"),
        ({"kind": "csv"}, "file"),
    ]:
        with pytest.raises(PathError, match=key):
            Path.from_spec(spec)
    with pytest.raises(PathError, match="radiuss"):
        Path.from_spec({"kind": "circle", "radiuss": 3.0})
    with pytest.raises(PathError, match="radius"):
        Path.from_spec({"kind": "circle", "radius": -3.0})
    with pytest.raises(PathError, match="ds"):
        Path.from_spec({"kind": "line", "length": 3.0, "ds": "fine"})
    with pytest.raises(PathError, match="ccw"):
        Path.from_spec({"kind": "circle", "radius": 3.0, "ccw": "yes"})
    with pytest.raises(PathError, match="start"):
        Path.from_spec({"kind": "line", "length": 3.0, "start": [1.0]})
    with pytest.raises(PathError, match="missing.csv"):
        Path.from_spec({"kind": "csv", "file": "missing.csv"}, base_dir=tmp_path)
    with pytest.raises(PathError, match="t_end"):
        Path.from_spec({"kind": "paper32", "t_start": 5.0, "t_end": 1.0})
    with pytest.raises(PathError):
        Path.from_spec(["kind", "line"])


# ----------------------------------------------------------------------------- property tests
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    R=st.floats(3.0, 60.0),
    phi=st.floats(0.0, 2 * math.pi),
    off=st.floats(-0.9, 0.9),
    frac=st.floats(0.05, 0.9),
)
def test_property_lookahead_on_circle(R, phi, off, frac):
    C = _circle_cache(round(R, 1))
    R = round(R, 1)
    L_d = frac * 2 * R  # < diameter: an intersection exists
    p = np.array([(R + off) * math.cos(phi), (R + off) * math.sin(phi)])
    s_proj, d, _ = C.project(p)
    q, s_t = C.lookahead_point(p, s_proj, L_d)
    # an intersection exists when L_d is below the largest distance from p to the circle,
    # R + |p| (at equality the circle is only touched, and the sampled polyline lies inside it)
    if d < L_d < 2 * R + off - 1e-2:
        assert abs(np.linalg.norm(q - p) - L_d) < 1e-9
        assert dist_to_circle(q, (0.0, 0.0), R) < 1e-3
        assert s_proj <= s_t <= s_proj + C.length


_CIRCLES: dict[float, Path] = {}


def _circle_cache(R):
    if R not in _CIRCLES:
        _CIRCLES[R] = circle(R, ds=0.1)
    return _CIRCLES[R]


@settings(max_examples=60, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2, max_size=8),
    q=st.tuples(st.floats(-60, 60), st.floats(-60, 60)),
)
def test_property_global_projection_is_nearest(pts, q):
    xy = np.array(pts)
    if np.hypot(*np.diff(xy, axis=0).T).sum() < 1.0:
        return
    P = Path.from_waypoints(xy, ds=0.5)
    s, d, ct = P.project(q)
    assert 0.0 <= s <= P.length
    # |cross-track| = distance, or 0 when q is on the extension of an end segment
    assert abs(abs(ct) - d) < 1e-12 or ct == 0.0
    np.testing.assert_allclose(np.linalg.norm(P.point_at(s) - np.array(q)), d, atol=1e-9)
    # brute force over a dense sampling of the (resampled) polyline
    dense = P.point_at(np.linspace(0.0, P.length, 20001))
    d_ref = np.min(np.linalg.norm(dense - np.array(q), axis=1))
    assert d <= d_ref + 1e-9
    assert d >= d_ref - P.length / 20000


# ----------------------------------------------------------------------------- package layout
# one minimal table per kind; a kind added to the registry without an entry here fails below
MINIMAL_SPECS = {
    "paper32": {"kind": "paper32", "t_end": 50.0},
    "figure_eight": {"kind": "figure_eight"},
    "line": {"kind": "line", "length": 12.0},
    "circle": {"kind": "circle", "radius": 3.0},
    "lemniscate": {"kind": "lemniscate"},
    "csv": {"kind": "csv", "file": "track.csv"},
}

# the accepted keys per kind before the registry replaced the if-ladder (messages unchanged)
KEYS_BEFORE_THE_REGISTRY = {
    "paper32": ("t_start", "t_end"),
    "figure_eight": ("A", "a", "B", "b", "t_start", "t_end", "closed"),
    "line": ("start", "heading", "length"),
    "circle": ("center", "radius", "start_angle", "ccw", "laps", "closed"),
    "lemniscate": ("a",),
    "csv": ("file", "scale", "closed"),
}


@pytest.fixture
def track_dir(tmp_path):
    (tmp_path / "track.csv").write_text("x,y\n0,0\n10,0\n10,10\n")
    return tmp_path


def test_public_names_import_from_the_package_and_their_modules():
    import vrs_symbolic.paths as paths

    assert paths.Path is path_geometry.Path
    assert paths.PathError is path_geometry.PathError
    assert paths.menger_curvature is path_geometry.menger_curvature
    assert paths.PATH_KINDS is path_builders.PATH_KINDS
    for name in paths.__all__:
        assert hasattr(paths, name), name
    assert issubclass(PathError, ValueError)


def test_path_kinds_are_the_registry():
    assert PATH_KINDS == tuple(path_builders.PATH_BUILDERS)
    assert PATH_KINDS == ("paper32", "figure_eight", "line", "circle", "lemniscate", "csv")
    assert set(MINIMAL_SPECS) == set(PATH_KINDS)
    builds = [b.build for b in path_builders.PATH_BUILDERS.values()]
    assert len(set(builds)) == len(builds)  # one builder function per kind
    for kind, builder in path_builders.PATH_BUILDERS.items():
        assert builder.kind == kind
        assert builder.keys == KEYS_BEFORE_THE_REGISTRY[kind]


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_each_kind_is_built_by_its_own_builder(kind, track_dir, monkeypatch):
    calls = []
    registry = path_builders.PATH_BUILDERS
    for name, builder in list(registry.items()):

        def spy(spec, _build=builder.build, _name=name):
            calls.append((_name, spec.kind))
            return _build(spec)

        monkeypatch.setitem(registry, name, path_builders.PathBuilder(name, builder.keys, spy))
    P = Path.from_spec(MINIMAL_SPECS[kind], base_dir=track_dir)
    assert calls == [(kind, kind)]
    assert isinstance(P, Path) and P.length > 0
    # the classmethod and the registry function are the same thing
    Q = path_builders.build_path(MINIMAL_SPECS[kind], base_dir=track_dir)
    assert np.array_equal(P.points, Q.points) and np.array_equal(P.s, Q.s) and P.length == Q.length


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_each_kind_rejects_an_unknown_key_naming_the_accepted_ones(kind, track_dir):
    spec = {**MINIMAL_SPECS[kind], "bogus": 1}
    accepted = ", ".join(("kind", "ds", "name") + KEYS_BEFORE_THE_REGISTRY[kind])
    expected = f"path spec (kind {kind!r}): unknown key(s) ['bogus']; accepted keys: {accepted}"
    with pytest.raises(PathError) as ei:
        Path.from_spec(spec, base_dir=track_dir)
    assert str(ei.value) == expected


@pytest.mark.parametrize("kind", [["line"], {"k": 1}, None, 3])
def test_a_kind_that_is_not_a_string_is_an_unknown_kind(kind):
    with pytest.raises(PathError, match="unknown kind") as ei:
        Path.from_spec({"kind": kind, "length": 3.0})
    for k in PATH_KINDS:
        assert k in str(ei.value)


def test_registering_a_kind_twice_is_refused():
    with pytest.raises(ValueError, match="'line'.*already registered"):
        path_builders.path_kind("line", keys=())
    with pytest.raises(TypeError, match="kind"):
        path_builders.path_kind("", keys=())


@pytest.mark.parametrize("kind", PATH_KINDS)
def test_paths_of_every_kind_pickle(kind, track_dir):
    P = Path.from_spec(MINIMAL_SPECS[kind], base_dir=track_dir)
    Q = pickle.loads(pickle.dumps(P))
    assert type(Q) is Path
    assert np.array_equal(Q.points, P.points) and np.array_equal(Q.s, P.s)
    assert (Q.length, Q.closed, Q.name, Q.ds) == (P.length, P.closed, P.name, P.ds)
    p = P.point_at(0.3 * P.length) + 0.2
    assert Q.project(p) == P.project(p)
    s = P.project(p)[0]
    assert Q.curvature_ahead(s) == P.curvature_ahead(s)
    q1, s1 = P.lookahead_point(p, s, 1.5)
    q2, s2 = Q.lookahead_point(p, s, 1.5)
    assert np.array_equal(q1, q2) and s1 == s2


# ----------------------------------------------------------------------------- CSV writing
@pytest.mark.parametrize(
    "spec",
    [
        {"kind": "paper32", "t_end": 30.0, "ds": 0.5},
        {"kind": "circle", "radius": 4.0, "ds": 0.3},
        {"kind": "line", "start": [1.0, -2.0], "heading": 0.7, "length": 9.1},
    ],
)
def test_csv_written_then_read_back_round_trips(tmp_path, spec):
    P = Path.from_spec(spec)
    f = tmp_path / "rt.csv"
    P.save_csv(f)
    text = f.read_text()
    assert text == path_io.csv_text(P)
    assert text.startswith("# x_m,y_m")
    # the rows are the samples bit for bit
    assert np.array_equal(np.array(path_io.parse_waypoints(text, str(f))), P.points)
    # read back as a path: the polyline of the samples, same closedness, same end points
    Q = Path.from_csv(f, closed=P.closed, ds=P.ds)
    assert Q.closed == P.closed and Q.name == "rt"
    chords = np.hypot(*np.diff(np.vstack([P.points, P.points[:1]]) if P.closed else P.points, axis=0).T).sum()
    assert Q.length == pytest.approx(chords, rel=1e-12)
    assert np.array_equal(Q.points[0], P.points[0])
    if not P.closed:
        assert np.array_equal(Q.points[-1], P.points[-1])
    if spec["kind"] == "line":  # collinear samples at k ds: read back at the same stations
        np.testing.assert_allclose(Q.s, P.s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(Q.points, P.points, rtol=0, atol=1e-12)
    # and the module functions are what the methods call
    g = tmp_path / "rt2.csv"
    path_io.save_csv(P, g)
    assert g.read_bytes() == f.read_bytes()
    R = path_io.read_csv(g, closed=P.closed, ds=P.ds, name="rt")
    assert np.array_equal(R.points, Q.points)


def test_racetrack_database_file_round_trips_through_save_csv(tmp_path):
    P = Path.from_csv(DATA / "racetrack_stadium.csv", closed=True, ds=0.5)
    f = tmp_path / "stadium.csv"
    P.save_csv(f)
    assert np.array_equal(np.array(path_io.parse_waypoints(f.read_text())), P.points)


def test_save_csv_argument_errors(tmp_path):
    P = Path.from_spec({"kind": "line", "length": 3.0})
    with pytest.raises(PathError, match="file: expected a file name"):
        P.save_csv(3)
    with pytest.raises(TypeError, match="path: expected a vrs_symbolic.paths.Path"):
        path_io.save_csv("not a path", tmp_path / "x.csv")


def _old_file(tmp_path):
    f = tmp_path / "track.csv"
    f.write_text("x,y\n0,0\n1,0\n")
    return f


def test_save_csv_failing_in_the_middle_of_the_write_leaves_the_old_file(tmp_path, monkeypatch):
    f = _old_file(tmp_path)
    before = f.read_bytes()
    real_fdopen = path_io.os.fdopen

    class HalfWriter:
        """Writes half of what it is given, then fails like a full disk."""

        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()
            return False

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            self.fh.flush()
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(path_io.os, "fdopen", lambda *a, **k: HalfWriter(real_fdopen(*a, **k)))
    P = Path.from_spec({"kind": "paper32", "t_end": 30.0})
    with pytest.raises(OSError, match="No space left"):
        P.save_csv(f)
    assert f.read_bytes() == before  # not truncated, not half-written
    assert sorted(x.name for x in tmp_path.iterdir()) == ["track.csv"]  # temp file removed


def test_save_csv_failing_at_the_rename_leaves_the_old_file(tmp_path, monkeypatch):
    f = _old_file(tmp_path)
    before = f.read_bytes()

    def refuse(src, dst):
        raise PermissionError(13, "Permission denied", str(dst))

    monkeypatch.setattr(path_io.os, "replace", refuse)
    with pytest.raises(PermissionError):
        Path.from_spec({"kind": "line", "length": 3.0}).save_csv(f)
    assert f.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["track.csv"]
