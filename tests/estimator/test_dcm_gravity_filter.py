"""The filtered gravity reference: accelerations that come and go average out in earth axes.

A body tilted 20 deg spins about the vertical at 300 deg/s (fast enough that every
accelerometer sample is trusted alike) while shaken at 1.3 Hz along a slanted earth axis,
half down, half north. Each sample's down direction is then tilted one way when the push is
downwards (gravity looks weaker) and less the other way when it is upwards: sample by sample
the errors do not cancel. Their earth-axes vectors do, the velocity being bounded. Exact
readings otherwise.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

import estimator
from dcm_motion import DECLINATION_RAD, G_M_S2, body_field

RATE_HZ = 200.0
SHAKE_M_S2 = 6.0


def shaken_spin(duration_s: float = 90.0):
    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    yaw = np.deg2rad(300.0) * t
    R = Rotation.from_euler("ZYX", np.column_stack([yaw, np.full_like(t, np.deg2rad(10)), np.full_like(t, np.deg2rad(20))])).as_matrix()
    rel = Rotation.from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]).as_rotvec() * RATE_HZ
    gyro = np.vstack([rel[:1], rel])
    accel_ned = SHAKE_M_S2 * np.sin(2 * np.pi * 1.3 * t)[:, None] * np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    f = np.einsum("nji,nj->ni", R, accel_ned - np.array([0.0, 0.0, G_M_S2]))
    return t, gyro, f, body_field(R), R


def inclination_deg(R_est, R_true):
    return np.degrees(np.arccos(np.clip(np.sum(R_est[:, 2, :] * R_true[:, 2, :], axis=1), -1.0, 1.0)))


def test_shaking_averages_out_with_the_filter_and_not_without():
    t, gyro, f, mag, R = shaken_spin()
    errors = {}
    for tau_s in (0.0, 1.0):
        config = estimator.DcmConfig(mag_declination_rad=DECLINATION_RAD, gravity_filter_time_s=tau_s)
        est = estimator.replay(t, gyro, f, mag_t_s=t, mag_uT=mag, config=config)
        errors[tau_s] = inclination_deg(est.R_body_to_ned, R)[t > 45.0]  # after start-up and settling
    # Per sample, the loop settles where the asymmetric tilts balance: about 5 deg here.
    assert errors[0.0].mean() > 3.0
    # Filtered over 1 s in earth axes the 1.3 Hz shake is attenuated 8 times and then averages
    # to zero over the loop's 5 s: what is left is the ripple, a tenth of a degree.
    assert errors[1.0].max() < 0.3
