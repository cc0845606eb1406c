"""The online iron learner through the binding: a synthetic tumble with known hard and soft
iron, clean and with corrupt magnetometer readings mixed in."""

from __future__ import annotations

import numpy as np
import pytest
from dcm_motion import at_rest_accel, body_field
from scipy.spatial.transform import Rotation

import estimator
from bench.score import soft_iron_error_ratio

RATE_HZ = 200.0
FIELD_NED_UT = np.array([20.0, 0.0, 45.0])
SOFT = np.array([[1.10, 0.05, -0.03], [0.05, 0.92, 0.04], [-0.03, 0.04, 1.06]])
HARD_UT = np.array([21.0, -13.0, 8.0])  # about half the field


def _tumble(duration_s: float = 60.0, seed: int = 3):
    """60 deg/s about an axis drawn anew every 2 s; magnetometer at 50 Hz, 0.2 uT noise."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    axes = rng.normal(size=(n // 400 + 1, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    rate = np.radians(60.0) * axes[np.arange(n) // 400]
    steps = Rotation.from_rotvec(rate / RATE_HZ).as_matrix()
    R = np.empty((n, 3, 3))
    R[0] = np.eye(3)
    for k in range(1, n):
        R[k] = R[k - 1] @ steps[k - 1]
    accel = at_rest_accel(R)
    mag = body_field(R, FIELD_NED_UT) @ SOFT.T + HARD_UT + rng.normal(0, 0.2, (n, 3))
    return t, rate, accel, t[::4].copy(), mag[::4].copy()


@pytest.fixture(scope="module")
def tumble():
    return _tumble()


def _learnt(tumble, mag_uT, precision="double"):
    t, gyro, accel, mag_t, _ = tumble
    est = estimator.replay(t, gyro, accel, mag_t_s=mag_t, mag_uT=mag_uT, precision=precision)
    hard = np.asarray(est.meta["mag_offset_uT"])
    soft_ratio = soft_iron_error_ratio(est.meta["mag_soft_iron"], SOFT, estimator.DcmConfig())
    return np.linalg.norm(hard - HARD_UT) / np.linalg.norm(FIELD_NED_UT), soft_ratio


@pytest.mark.parametrize("precision", estimator.PRECISIONS)
def test_hard_and_soft_iron_learnt_from_a_tumble(tumble, precision):
    hard_ratio, soft_ratio = _learnt(tumble, tumble[4], precision)
    # the online target is 2 % of the field after 60 s; 0.2 uT noise and the summed
    # gyro turn leave about 0.1 % here (measured 0.09 %, soft 0.3 %)
    assert hard_ratio < 0.01
    assert soft_ratio < 0.01


@pytest.mark.parametrize("value", [5000.0, 500.0, 0.0, 1e-20, np.nan, 1e30])
@pytest.mark.parametrize("where", ["first readings", "scattered"])
def test_corrupt_readings_do_not_poison_the_learner(tumble, value, where):
    """Spikes (within and beyond the reject limit), zeros, denormals and NaN, among the first
    readings (before any residual is known) or as 2 % of all: each is rejected or gated."""
    mag = tumble[4].copy()
    if where == "first readings":
        mag[:3] = value
    else:
        idx = np.random.default_rng(1).choice(len(mag), len(mag) // 50, replace=False)
        mag[idx] = value
    hard_ratio, _ = _learnt(tumble, mag)
    # as clean (0.09 %) within a few tenths: measured 0.06-0.26 % over these cases; before the
    # residual had a prior, three 5000 uT spikes first left it 102 % off
    assert hard_ratio < 0.01
