"""What the report's sections share: the number format of its tables, and which scenarios
have random inputs (repeated over seeds). Below every other module of ``vrs_symbolic.report``."""

from __future__ import annotations

__all__ = ["has_random_inputs"]


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)


def has_random_inputs(sc) -> bool:
    """Whether a scenario's runs depend on its seed (speed noise, stick-slip ground, link-force
    noise, sensor errors); without, every seed gives the same run."""
    return bool(sc.formation is not None and (sc.speed_noise_mps > 0 or sc.stick_slip_amplitude > 0
                                               or sc.link_force_noise_n > 0 or sc.sensors.noisy))
