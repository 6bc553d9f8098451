"""Helpers shared by several test modules (imported as ``helpers``: tests/ is on sys.path).

Independent references written out with numpy, and the set-up steps several tests repeat.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

#: The checkout under test (the folder that holds tests/ and vrs_symbolic/).
REPO = Path(__file__).resolve().parent.parent


def checkout_env(**extra: str) -> dict[str, str]:
    """The environment of a child process that runs the checkout under test, not an installed
    copy: this ``PYTHONPATH`` first, then the caller's; ``extra`` variables on top."""
    paths = [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths), **extra}


def numpy_tracking_error(q_read, q_r):
    """eq (17) written out: the body-frame position error and the wrapped heading error."""
    dx, dy = q_r[..., 0] - q_read[..., 0], q_r[..., 1] - q_read[..., 1]
    c, s = np.cos(q_read[..., 2]), np.sin(q_read[..., 2])
    e_th = np.angle(np.exp(1j * (q_r[..., 2] - q_read[..., 2])))
    return np.stack([c * dx + s * dy, -s * dx + c * dy, e_th], axis=-1)


def drawn_noise(sc):
    """The (K, N, 5) measurement noise a run of scenario ``sc`` draws (speed noise, sensor errors)."""
    from vrs_symbolic.sim import module_drive, resolve_inputs, vrs_motion

    sc_, gs, path, fm = resolve_inputs(sc)
    vrs, q_F0 = vrs_motion(sc_, gs, path, fm)
    return module_drive(sc_, fm, vrs, q_F0).noise
