"""Physical links between modules: compliant connectors with revolute joints, their wrench on eq (16).

Each link joins a point r_a fixed in module a's body frame to a point r_b fixed in module b's
(:data:`~vrs_symbolic.symbolic.layouts.LINK_PARAMETERS`) by a connector of rest length L0 with a
revolute joint at each end (free in the plane, the paper's "rotational freedom"), made
compliant: a spring-damper along the line between the two points::

    P_i = p_i + R(th_i) r_i,   Pdot_i = v_i e_i + v_lat,i n_i + omega_i J R(th_i) r_i
    d = P_b - P_a,   F_a = (k (|d| - L0) + c d|d|/dt) d/|d|  (|F_a| clipped to f_max),   F_b = -F_a

(e_i the heading, n_i = J e_i its left normal, J the rotation by pi/2); L0 = 0 makes a single
compliant pin. (The simulator passes f_max = inf and models a ``force_limit_n`` as a breakaway
instead: :class:`vrs_symbolic.sim.linked.Breakaway`.) An optional torsion spring on the relative heading adds M_a = k_rot wrap(th_b -
th_a), M_b = -M_a (k_rot = 0 by default: free joints, as in the paper).

**Default geometry: the module centres, L0 = the slot distance.** The formation loader puts the
joints at the module centres (:mod:`vrs_symbolic.formation`). A pin midway between the slots,
fixed in both body frames, is inconsistent with the module references of eq (13): in a turn
each module heads along its own slot velocity, so the headings differ by up to
atan(l omega_F / v_F) and body-fixed pins 0.5-0.9 m from the centres are pulled apart. Measured
with such pins (2e4 N/m, admittance off): exp1 mean error after 5 s 1.16 m, exp2 3.0 m (the
independent modules: 0.052 and 0.527 m); with centre joints 0.054 and 0.69 m.

**How the module takes the force.** Module i gets, in its body frame, the longitudinal force
F_long = e_i . F_i, the lateral force F_lat = n_i . F_i and the yaw moment
M_z = (R(th_i) r_i) x F_i (+ the torsion moment) about its centre. F_long and M_z are the
external wrench that eq (16) adds to Bbar tau. The lateral component is taken by a
**lateral-slip model** of the tracks: the linked plant carries each module's sideways velocity
v_lat (:data:`~vrs_symbolic.symbolic.layouts.LINKED_PLANT_STATE`), resisted by the ground with
the track-soil law of the turning moment, f_lat = mu_turn m g tanh(v_lat / v_smooth) + c_v v_lat
(mu_turn is the lateral friction coefficient whose distribution along the track gives eq (16)'s
turning moment mu_turn m g L_track / 4), and the rigid-body terms of a body frame that turns::

    m (vdot - v_lat omega) = (Bbar tau)_1 - f_v + F_long
    I omegadot             = (Bbar tau)_2 - f_omega + M_z
    m (v_latdot + v omega) = F_lat - f_lat
    pdot = v e + v_lat n

With v_lat = 0 these are eqs (15)-(16). Why not "no lateral slip": the tracks would then hold
every lateral load without limit, two nonholonomic modules on one joint are over-constrained
(4 track velocities, 2 free motions), and a link across the direction of travel (parallel2)
would have no effect on the dynamics at all; with pins and no slip the exp1 pair folded over
(2.9 m mean error after 5 s). Tracked vehicles skid sideways under loads above mu_turn m g,
which this model lets them do. Consequence: the linked plant creeps sideways in turns (the
smoothed Coulomb law), so even with vanishing links it is not bit-identical to the unlinked
plant (exp1 with k = 1e-9 N/m: mean error 0.0467 m against 0.0452 m).

**Energy.** With E = sum_i (m_i (v_i^2 + v_lat,i^2) + I_i omega_i^2)/2 + sum_links (k (|d| -
L0)^2 + k_rot dth^2)/2, without actuation and without ground resistance dE/dt = -sum_links
c (d|d|/dt)^2 <= 0: the links are passive (the rotating-frame terms do no work) when they have
no force limit (a clipped force is a slip clutch, not a spring).

**Newton's third law** holds per link: F_b = -F_a, both along the line P_a P_b (a central force,
so the pair has no net moment about any point either).

**Integration.** Explicit RK4 at the plant rate (1 kHz in the scenarios). At the shipped 2e4 N/m
and 800 N s/m between 36 kg modules the stiffest mode (relative translation, reduced mass 18 kg)
has omega_n = 33 rad/s and c/m_red = 44 1/s: h lambda <= 0.06 at h = 1 ms, far inside RK4's
stability region (|h lambda| < 2.8); the lateral Coulomb slope mu_turn m g / (v_smooth m) =
59 1/s gives 0.06 too. An implicit step is not needed at realistic stiffness: with the same
damping ratio, |h lambda| is still 0.75 at 1e7 N/m.
"""

from __future__ import annotations

import functools

import casadi as ca

from vrs_symbolic._expr import integer
from vrs_symbolic.param_blocks import ModelParams
from vrs_symbolic.symbolic._util import unpack, wrap_angle
from vrs_symbolic.symbolic.frames import rotation
from vrs_symbolic.symbolic.layouts import LINK_PARAMETERS, LINKED_PLANT_STATE, TORQUES
from vrs_symbolic.symbolic.module import kinematics, saturate_torque, velocity_dynamics

__all__ = ["attachment_point", "attachment_velocity", "connector_separation", "connector_length", "lateral_resistance", "connector_force", "module_wrench", "link_forces",
           "linked_energy_function",
           "link_forces_function", "linked_plant_ode_function", "check_pairs", "check_zero_parameters"]


def check_pairs(n_modules: int, pairs) -> tuple[tuple[int, int], ...]:
    """The link structure as a tuple of (a, b) module indices, checked (a structural key)."""
    N = integer(n_modules, where="n_modules", minimum=1)
    out = []
    for pair in pairs:
        a, b = (int(i) for i in pair)
        if not (0 <= a < N and 0 <= b < N) or a == b:
            raise ValueError(f"pairs: expected distinct module indices in [0, {N}), got {tuple(pair)!r}")
        out.append((a, b))
    if not out:
        raise ValueError("pairs: expected at least one link")
    return tuple(out)


def check_zero_parameters(n_links: int, zero_parameters) -> tuple[tuple[int, str], ...]:
    """Link parameters that are structurally zero, as sorted (link index, LINK_PARAMETERS name) pairs.

    A parameter that is exactly zero in a formation (the joints at the module centres: ax, ay,
    bx, by; free joints: k_rot) is structure like the pairs: the plant is built with it
    folded in (``0 * x`` and ``x + 0`` vanish from the graph), which computes the same numbers
    with fewer operations.
    """
    out = set()
    for item in zero_parameters:
        j, name = item
        if isinstance(j, bool) or int(j) != j or not 0 <= int(j) < n_links or name not in LINK_PARAMETERS.entries:
            raise ValueError(f"zero_parameters: expected (link index in [0, {n_links}), one of "
                             f"{LINK_PARAMETERS.entries}) pairs, got {item!r}")
        out.add((int(j), str(name)))
    return tuple(sorted(out))


def attachment_point(q, r_body):
    """P = p + R(th) r: the world position of a point fixed in the module's body frame."""
    return q[0:2] + ca.mtimes(rotation(q[2]), r_body)


def attachment_velocity(q, V, v_lat, r_body):
    """Pdot = v e + v_lat n + omega J R(th) r (e heading, n = J e its left normal)."""
    arm = ca.mtimes(rotation(q[2]), r_body)
    c, s = ca.cos(q[2]), ca.sin(q[2])
    return ca.vertcat(V[0] * c - v_lat * s - V[1] * arm[1], V[0] * s + v_lat * c + V[1] * arm[0])


def connector_separation(xa, xb, lp):
    """Separation d (2, world) of a connector's attachment points, b's minus a's, and its rate:
    ``xa``, ``xb`` the unpacked LINKED_PLANT_STATE of the two modules, ``lp`` the link's
    unpacked LINK_PARAMETERS (the geometry the force and the energy of a link share)."""
    d = attachment_point(xb.q, lp.attach_b) - attachment_point(xa.q, lp.attach_a)
    d_dot = (attachment_velocity(xb.q, xb.V, xb.v_lat, lp.attach_b)
             - attachment_velocity(xa.q, xa.V, xa.v_lat, lp.attach_a))
    return d, d_dot


def lateral_resistance(v_lat, mp):
    """f_lat: the ground's resistance to sideways track slip (the turning-moment law's coefficient)."""
    return mp.mu_turn * mp.m * mp.g * ca.tanh(v_lat / mp.v_smooth) + mp.c_v * v_lat


def connector_length(d):
    """|d| of a connector separation, regularised by 1e-9 m (a pin at zero separation keeps a finite direction d / |d|)."""
    return ca.sqrt(ca.sumsqr(d) + 1e-18)


def connector_force(d, d_dot, L0, k, c, f_max):
    """F_a on module a (world frame): the spring-damper along the connector, |F_a| clipped to ``f_max``.

    F_a = (k (|d| - L0) + c d|d|/dt) d / |d|, d = P_b - P_a (a central force: equal and opposite
    on the two ends, along the line through them). |d| is regularised by 1e-9 m, so a pin
    (L0 = 0) at zero separation has no force instead of an undefined direction.
    """
    length = connector_length(d)
    unit = d / length
    force = (k * (length - L0) + c * ca.dot(d_dot, unit)) * unit
    size = ca.sqrt(ca.sumsqr(force))
    # the clip as a branch, not fmin(1, f_max / size): the same value, and a derivative that is 0
    # (not NaN) while the force is below the limit, also without one (f_max = inf; the tuner's gradients)
    return force * ca.if_else(size > f_max, f_max / ca.fmax(size, 1e-12), 1)


def module_wrench(q, r_body, force):
    """(F_long, F_lat, M_z) on a module from a world ``force`` applied at its body point ``r_body``."""
    arm = ca.mtimes(rotation(q[2]), r_body)
    c, s = ca.cos(q[2]), ca.sin(q[2])
    return c * force[0] + s * force[1], -s * force[0] + c * force[1], arm[0] * force[1] - arm[1] * force[0]


def link_forces(X, links, pairs):
    """Link forces of a formation state (expressions).

    ``X`` (6 x N) linked plant states (:data:`LINKED_PLANT_STATE`), ``links`` (9 x L) link
    parameters, ``pairs`` the (a, b) indices. Returns ``force`` (2 x L, world, on module a),
    ``separation`` (2 x L, d = P_b - P_a), ``wrench`` (3 x N: F_long, F_lat, M_z in each body
    frame) and ``net`` (2 x N, the world-frame sum of the link forces on each module: what its
    connector sensors measure).
    """
    N = X.size2()
    zero = ca.DM.zeros(1, 1)
    F_long, F_lat, M_z, net_x, net_y = [zero] * N, [zero] * N, [zero] * N, [zero] * N, [zero] * N
    forces, seps = [], []
    for j, (a, b) in enumerate(pairs):
        lp = LINK_PARAMETERS.unpack(links[:, j])
        xa, xb = LINKED_PLANT_STATE.unpack(X[:, a]), LINKED_PLANT_STATE.unpack(X[:, b])
        d, d_dot = connector_separation(xa, xb, lp)
        F = connector_force(d, d_dot, lp.L0, lp.k, lp.c, lp.f_max)
        torsion = lp.k_rot * wrap_angle(xb.th - xa.th)
        for i, q, r, f, m in ((a, xa.q, lp.attach_a, F, torsion), (b, xb.q, lp.attach_b, -F, -torsion)):
            fl, fs, mz = module_wrench(q, r, f)
            F_long[i], F_lat[i], M_z[i] = F_long[i] + fl, F_lat[i] + fs, M_z[i] + mz + m
            net_x[i], net_y[i] = net_x[i] + f[0], net_y[i] + f[1]
        forces.append(F)
        seps.append(d)
    wrench = ca.vertcat(ca.horzcat(*F_long), ca.horzcat(*F_lat), ca.horzcat(*M_z))
    net = ca.vertcat(ca.horzcat(*net_x), ca.horzcat(*net_y))
    return ca.horzcat(*forces), ca.horzcat(*seps), wrench, net


@functools.lru_cache(maxsize=None)
def link_forces_function(n_modules: int, pairs) -> ca.Function:
    """``link_forces(X[6xN], links[9xL]) -> (force[2xL], separation[2xL], wrench[3xN], net[2xN])``."""
    pairs = check_pairs(n_modules, pairs)
    N, L = int(n_modules), len(pairs)
    X, links = ca.SX.sym("X", LINKED_PLANT_STATE.size, N), ca.SX.sym("links", LINK_PARAMETERS.size, L)
    force, sep, wrench, net = link_forces(X, links, pairs)
    return ca.Function("link_forces", [X, links], [force, sep, wrench, net], ["X", "links"],
                       ["force", "separation", "wrench", "net"])


@functools.lru_cache(maxsize=None)
def linked_plant_ode_function(n_modules: int, pairs, zero_parameters=()) -> ca.Function:
    """``linked_plant_ode(x[6N], tau[2N], p[13N+9L]) -> xdot[6N]``: eqs (15)-(16) of N modules with the links' wrench.

    With the lateral-slip model of the module doc. ``x`` and ``tau`` are the (6 x N) states
    (:data:`LINKED_PLANT_STATE`) and (2 x N) torques stacked column by column;
    ``p`` is the (13 x N) plant parameters followed by the (9 x L) link parameters, each
    column-major. The signature is an ODE's (x, u, p), so the period integrator of
    :func:`vrs_symbolic.symbolic.module.zoh_integrator_function` steps it.
    ``zero_parameters``: (link, name) entries of the link parameters folded in as zero
    (:func:`check_zero_parameters`); those entries of ``p`` are then not read.
    """
    pairs = check_pairs(n_modules, pairs)
    zero_parameters = check_zero_parameters(len(pairs), zero_parameters)
    N, L = int(n_modules), len(pairs)
    n_p = ModelParams.size()
    n_x = LINKED_PLANT_STATE.size
    x, tau = ca.SX.sym("x", n_x * N), ca.SX.sym("tau", TORQUES.size * N)
    p = ca.SX.sym("p", n_p * N + LINK_PARAMETERS.size * L)
    X = ca.reshape(x, n_x, N)
    T = ca.reshape(tau, TORQUES.size, N)
    plant = ca.reshape(p[: n_p * N], n_p, N)
    links = ca.reshape(p[n_p * N:], LINK_PARAMETERS.size, L)
    _, _, wrench, _ = link_forces(X, links, pairs)
    columns = []
    for i in range(N):
        mp = unpack(plant[:, i], ModelParams)
        xi = LINKED_PLANT_STATE.unpack(X[:, i])
        tau_applied = saturate_torque(T[:, i], mp.tau_max)
        F_long, F_lat, M_z = wrench[0, i], wrench[1, i], wrench[2, i]
        c, s = ca.cos(xi.th), ca.sin(xi.th)
        pose_rate = kinematics(xi.q, xi.V) + ca.vertcat(-xi.v_lat * s, xi.v_lat * c, 0)  # eq (15) + lateral slip
        # eq (16) with the links' wrench and the rotating-frame term m v_lat omega of the lateral slip
        V_rate = velocity_dynamics(xi.V, tau_applied, mp, ca.vertcat(F_long + mp.m * xi.v_lat * xi.omega, M_z))
        v_lat_rate = (F_lat - lateral_resistance(xi.v_lat, mp)) / mp.m - xi.v * xi.omega
        columns.append(ca.vertcat(pose_rate, V_rate, v_lat_rate))
    xdot = ca.vertcat(*columns)
    if zero_parameters:  # substituted, the graph is rebuilt with casadi's x * 0 -> 0, x + 0 -> x
        rows = [n_p * N + LINK_PARAMETERS.size * j + LINK_PARAMETERS.index(name) for j, name in zero_parameters]
        xdot = ca.substitute(xdot, ca.vertcat(*[p[r] for r in rows]), ca.DM.zeros(len(rows)))
    # cse: each module's cos/sin(th) and the shared link terms are computed once
    return ca.Function("linked_plant_ode", [x, tau, p], [xdot], ["x", "tau", "p"], ["xdot"], {"cse": True})


@functools.lru_cache(maxsize=None)
def linked_energy_function(n_modules: int, pairs) -> ca.Function:
    """``linked_energy(x[6N], p[13N+9L]) -> (E, damper_power)``: the energy of the module doc and sum c (d|d|/dt)^2.

    E = sum_i (m_i (v_i^2 + v_lat,i^2) + I_i omega_i^2) / 2 + sum_links (k (|d| - L0)^2 +
    k_rot wrap(th_b - th_a)^2) / 2. Along :func:`linked_plant_ode_function` with no torques and
    no ground resistance, dE/dt = -damper_power (the passivity check of
    :mod:`vrs_symbolic.verify.links`).
    """
    pairs = check_pairs(n_modules, pairs)
    N, L = int(n_modules), len(pairs)
    n_p, n_x = ModelParams.size(), LINKED_PLANT_STATE.size
    x, p = ca.SX.sym("x", n_x * N), ca.SX.sym("p", n_p * N + LINK_PARAMETERS.size * L)
    X = ca.reshape(x, n_x, N)
    plant = ca.reshape(p[: n_p * N], n_p, N)
    links = ca.reshape(p[n_p * N:], LINK_PARAMETERS.size, L)
    E, power = 0, 0
    for i in range(N):
        mp, xi = unpack(plant[:, i], ModelParams), LINKED_PLANT_STATE.unpack(X[:, i])
        E += (mp.m * (xi.v**2 + xi.v_lat**2) + mp.I * xi.omega**2) / 2
    for j, (a, b) in enumerate(pairs):
        lp = LINK_PARAMETERS.unpack(links[:, j])
        xa, xb = LINKED_PLANT_STATE.unpack(X[:, a]), LINKED_PLANT_STATE.unpack(X[:, b])
        d, d_dot = connector_separation(xa, xb, lp)
        length = connector_length(d)
        E += (lp.k * (length - lp.L0) ** 2 + lp.k_rot * wrap_angle(xb.th - xa.th) ** 2) / 2
        power += lp.c * ca.dot(d_dot, d / length) ** 2
    return ca.Function("linked_energy", [x, p], [E, power], ["x", "p"], ["E", "damper_power"])
