"""Sustained coordinated turns, as an aircraft flies them, without a speed input.

In a coordinated turn the accelerometer reads "level": the specific force lies along body z
with magnitude g / cos(bank), so it points 30 deg away from gravity at a 30 deg bank, for as
long as the turn lasts (minutes). The estimator must hold the attitude on the gyro, with the
offset it learnt before the turn, rather than follow that false gravity or learn it as an
offset. Readings are exact (closed form) apart from a constant gyro offset.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import estimator
from dcm_motion import DECLINATION_RAD, FIELD_NED_UT, G_M_S2, angle_error_rad, body_field

RATE_HZ = 100.0
SPEED_M_S = 55.0
GYRO_OFFSET_RAD_S = np.deg2rad([1.5, -2.0, 1.0])  # a consumer gyro's turn-on offset


def coordinated_turn(bank_deg: float, level_s: float = 60.0, turn_s: float = 180.0, roll_s: float = 4.0):
    """Level flight, a smooth roll into a level coordinated turn held for turn_s, then out.

    R = Rz(heading) Rx(bank); the heading rate is g tan(bank) / V, the acceleration the
    centripetal V heading_rate towards the centre; specific force f = R^T (a - g). Body rates
    are the exact rotation between consecutive samples, as the estimator integrates them.
    """
    total_s = level_s + turn_s + 2 * roll_s + 20.0
    t = np.arange(int(total_s * RATE_HZ)) / RATE_HZ
    ramp = np.clip((t - level_s) / roll_s, 0, 1) - np.clip((t - level_s - roll_s - turn_s) / roll_s, 0, 1)
    bank = np.deg2rad(bank_deg) * (0.5 - 0.5 * np.cos(np.pi * ramp))  # smooth in and out
    heading_rate = G_M_S2 * np.tan(bank) / SPEED_M_S
    heading = np.concatenate([[0.3], 0.3 + np.cumsum(heading_rate[1:]) / RATE_HZ])
    R = Rotation.from_euler("ZYX", np.column_stack([heading, np.zeros_like(t), bank])).as_matrix()
    rel = Rotation.from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]).as_rotvec() * RATE_HZ
    gyro = np.vstack([rel[:1], rel]) + GYRO_OFFSET_RAD_S
    accel_ned = SPEED_M_S * heading_rate[:, None] * np.column_stack([-np.sin(heading), np.cos(heading), np.zeros_like(t)])
    f = np.einsum("nji,nj->ni", R, accel_ned - np.array([0.0, 0.0, G_M_S2]))
    in_turn = (t > level_s + roll_s) & (t < level_s + roll_s + turn_s)
    return t, gyro, f, body_field(R), R, in_turn


@pytest.mark.parametrize("bank_deg", [30.0, 45.0])
def test_sustained_turn_does_not_diverge(bank_deg):
    t, gyro, f, mag, R, in_turn = coordinated_turn(bank_deg)
    config = estimator.DcmConfig(mag_declination_rad=DECLINATION_RAD)
    est = estimator.replay(t, gyro, f, mag_t_s=t, mag_uT=mag, config=config)
    err_deg = np.rad2deg(angle_error_rad(est.R_body_to_ned, R))
    # The offset is learnt in the minute of level flight (start-up: seconds), so the turn is
    # flown on a gyro good to a few hundredths of a deg/s; 3 min of that, plus the little
    # pull the distrusted accelerometer still has at the edges of the turn, stays well inside
    # 5 deg. Following the false gravity would make it the bank angle (30-45 deg).
    assert err_deg[in_turn].max() < 5.0
    # No offset wound up by either reference: within 0.1 deg/s of the truth all through.
    bias_err = np.rad2deg(np.linalg.norm(est.gyro_bias_rad_s - GYRO_OFFSET_RAD_S, axis=1))
    assert bias_err[in_turn].max() < 0.1
    # Nothing restarted mid-turn, and after the roll-out the estimate is still good.
    assert est.meta["diagnostics"]["recoveries"] == 0
    assert err_deg[-100:].max() < 3.0


def test_forward_speed_compensates_the_centripetal_acceleration():
    """With the speed known, omega x V is removed from the accelerometer: gravity is followed
    all through the turn and agrees with the DCM (Premerlani & Bizard's compensation)."""
    t, gyro, f, mag, R, in_turn = coordinated_turn(30.0, turn_s=60.0)
    stream = estimator.DcmEstimator(estimator.DcmConfig(mag_declination_rad=DECLINATION_RAD))
    stream.set_forward_speed(SPEED_M_S)
    errors, trusts = [], []
    for i in range(len(t)):
        stream.update_imu(t[i], gyro[i], f[i])
        stream.update_mag(t[i], mag[i])
        if in_turn[i]:
            d = stream.diagnostics
            errors.append(d["gravity_error_rad"])
            trusts.append(d["accel_trust"])
    # Exact readings: the compensated accelerometer is gravity to within what the bias
    # estimate leaves, and fully trusted: the offset is learnt in the minute of level flight,
    # its last hundredths of a deg/s with the steady loop (start-up raises the integral gain
    # only at rest), which leaves tenths of a degree as the turn begins (measured 0.65).
    assert np.rad2deg(np.max(np.abs(errors))) < 0.75
    assert np.min(trusts) > 0.99


def test_clipped_gyro_at_rest_recovers_on_evidence():
    """A wrong attitude with the accelerometer plainly gravity (|a| = g, direction still)
    is found again after recovery_time_s, with the start-up gains."""
    n = int(130 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    R_true = Rotation.from_euler("ZYX", [40, 5, -8], degrees=True).as_matrix()
    gyro = np.tile(GYRO_OFFSET_RAD_S, (n, 1))
    gyro[int(60 * RATE_HZ):int(60.5 * RATE_HZ), 0] = 2.0  # half a second clipped: 57 deg of roll
    f = np.tile(R_true.T @ [0.0, 0.0, -G_M_S2], (n, 1))
    mag = np.tile(R_true.T @ FIELD_NED_UT, (n, 1))
    est = estimator.replay(t, gyro, f, mag_t_s=t, mag_uT=mag, config=estimator.DcmConfig(mag_declination_rad=DECLINATION_RAD))
    err_deg = np.rad2deg(angle_error_rad(est.R_body_to_ned, np.broadcast_to(R_true, (n, 3, 3))))
    assert err_deg[(t > 60.5) & (t < 62)].min() > 30  # really thrown off
    assert est.meta["diagnostics"]["recoveries"] >= 1
    # Evidence for recovery_time_s (10 s, plus the 1 s filter) and a start-up's convergence
    # (seconds); the offset learnt meanwhile settles within the following half minute.
    assert err_deg[t > 80].max() < 3.0
    assert err_deg[t > 110].max() < 0.5


def test_take_off_run_after_rest_is_not_learnt_as_offset():
    """At rest for 8 s, then 20 s of 2.5 m/s^2 forward acceleration without rotation (a take-off
    run), as a flight controller sees it after its boot calibration (no gyro offset). Start-up
    finds the attitude at rest and ends when motion begins, so the run's false tilt (14 deg)
    is neither followed with raised gains nor learnt: the integrator holds beyond
    integral_error_limit_rad."""
    n = int(40 * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    accel_ned = np.zeros((n, 3))
    accel_ned[(t >= 8) & (t < 28), 0] = 2.5
    f = accel_ned - np.array([0.0, 0.0, G_M_S2])  # level, heading north: body = NED
    R_true = np.broadcast_to(np.eye(3), (n, 3, 3))
    mag = np.tile(FIELD_NED_UT, (n, 1))
    est = estimator.replay(t, np.zeros((n, 3)), f, mag_t_s=t, mag_uT=mag,
                           config=estimator.DcmConfig(mag_declination_rad=DECLINATION_RAD))
    bias_deg_s = np.rad2deg(np.abs(est.gyro_bias_rad_s)).max(axis=1)
    # kp 0.2/s pulls the tilt towards the false gravity until the 3 deg integral limit and the
    # 8 deg rejection; what ki 0.02/s^2 learns while the error is below 3 deg (about 0.03 rad
    # for 4 s: 0.14 deg/s at most) stays under 0.2 deg/s. Raised start-up gains would learn
    # several deg/s.
    assert bias_deg_s.max() < 0.2
    err_deg = np.rad2deg(angle_error_rad(est.R_body_to_ned, R_true))
    assert err_deg.max() < 10.0
    assert err_deg[t > 38].max() < 3.0
