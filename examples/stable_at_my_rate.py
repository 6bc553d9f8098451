"""Is my gain set stable at my control rate?

``verify`` checks the Lyapunov conditions of the paper in continuous time, and then the
sampled-data loop at the control rate: the kinematic loop held over one period is stable only
up to a reference speed, v_r T < 2 K_th / K_y on straight lines. Run
``python examples/stable_at_my_rate.py``; ``vrs verify --gains paper --rate 20`` runs the same
checks (with 10^6 samples).
"""

from vrs_symbolic import OperatingRegion, load_gains, max_stable_reference_speed
from vrs_symbolic.verify import verify

gains = load_gains("paper")
K = gains.module
print(f"gains: K_x={K.K_x:g} K_y={K.K_y:g} K_th={K.K_th:g}")

# 1. Where the modules will drive: reference speeds up to 5 m/s, turn rates up to 1 rad/s.
region = OperatingRegion(vr_max=5.0, omega_r_max=1.0)

for rate_hz in (10.0, 20.0, 50.0):
    # fewer samples than the published check (10^6) to keep the example short
    result = verify(gains, rate_hz=rate_hz, region=region, n_samples=100_000, n_starts=8)
    d = result.to_dict()
    print(f"\n{rate_hz:g} Hz: {'OK' if result.ok else f'{len(result.violations)} violation(s)'}")
    print(f"  sampled loop stable for v_r < {d['discrete_max_stable_vr_mps']:.2f} m/s over the region "
          f"(analytic straight-line bound 2 K_th / (K_y T) = {2 * K.K_th / K.K_y * rate_hz:.2f} m/s)")
    for violation in result.violations:
        print(f"  violation: {violation.check}: {violation.message}")

# 2. The largest stable reference speed at a rate of your own, straight and turning.
bound = max_stable_reference_speed(K, 50.0, omega_r_values=(0.0, 0.5, 1.0))
print(f"\n50 Hz: stable up to v_r = {bound['max_stable_vr_mps']:.1f} m/s")
