"""How large a gyro offset the estimator finds at rest, with no boot calibration.

A still, level body (200 Hz IMU, the magnetometer at the same rate, an exact field) whose gyro
reads only its offset [x, -x/2, 0.3 x] deg/s, for 60 s with the default settings: the offset
learnt and the attitude error at 10, 30 and 60 s, for x up to a consumer part's 20 deg/s
turn-on tolerance. Start-up must find the offset at rest; one it cannot find leaves the
attitude lost.

Run: .venv/bin/python benchmarks/gyro_offset_at_rest.py
"""

from __future__ import annotations

import numpy as np

import estimator
from bench.score import attitude_errors

RATE_HZ = 200.0
DURATION_S = 60.0
FIELD_NED_UT = np.array([20.0, 0.0, 45.0])
G = 9.80665


def main() -> None:
    n = int(RATE_HZ * DURATION_S)
    t = np.arange(n) / RATE_HZ
    accel = np.tile([0.0, 0.0, -G], (n, 1))
    mag = np.tile(FIELD_NED_UT, (n, 1))  # level, heading north: body axes are NED
    level_north = np.broadcast_to(np.eye(3), (n, 3, 3))  # the true attitude throughout
    at = np.searchsorted(t, [10.0, 30.0, DURATION_S - 1.0 / RATE_HZ])
    print(f"{'x (deg/s)':>10}  {'offset learnt (deg/s)':>26}  attitude error at 10 / 30 / 60 s (deg)")
    for x in (1, 2, 3, 5, 8, 12, 15, 16, 18, 20):
        offset_rad_s = np.radians([x, -0.5 * x, 0.3 * x])
        est = estimator.replay(t, np.tile(offset_rad_s, (n, 1)), accel, mag_t_s=t, mag_uT=mag)
        total_rad, _, _ = attitude_errors(est.R_body_to_ned, level_north)
        err = np.degrees(total_rad)[at]
        learnt = np.degrees(est.gyro_bias_rad_s[-1])
        shown = " ".join(f"{v:7.2f}" for v in learnt)
        print(f"{x:>10}  {shown:>26}  {err[0]:7.2f} {err[1]:7.2f} {err[2]:7.2f}")


if __name__ == "__main__":
    main()
