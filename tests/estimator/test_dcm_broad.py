"""Real data: the estimator with its default config on a BROAD trial (hand-held IMU, optical
motion-capture truth), scored as BROAD scores it. Skipped where ../shared/data is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import estimator

BROAD = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "broad"
TRIAL = BROAD / "01_undisturbed_slow_rotation_A.mat"
# v_enu = M v_ned with M = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]: BROAD's earth frame is ENU.
NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

pytestmark = pytest.mark.skipif(not TRIAL.exists(), reason=f"BROAD data not found at {BROAD}")


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def test_slow_rotation_trial_within_bound():
    import scipy.io as spio
    from scipy.spatial.transform import Rotation

    d = spio.loadmat(TRIAL)
    rate = float(np.squeeze(d["sampling_rate"]))
    gyr, acc, mag = (np.ascontiguousarray(d[k], dtype=np.float64) for k in ("imu_gyr", "imu_acc", "imu_mag"))
    t = np.arange(len(gyr)) / rate
    movement = np.squeeze(d["movement"]).astype(bool)
    ok = np.isfinite(d["opt_quat"]).all(axis=1)
    # The IMU's own axes go in as they are (any right-handed body axes will do); BROAD's ENU
    # reference is aligned with magnetic north, so declination is 0 and no offset is removed.
    est = estimator.replay(t, gyr, acc, mag_t_s=t, mag_uT=mag)
    R_est_enu = NED_TO_ENU @ est.R_body_to_ned[ok]
    R_ref = _quat_to_matrix(d["opt_quat"][ok])
    # BROAD's error: q_err = q_est conj(q_ref) in the earth frame; total 2 acos|w|, heading
    # 2 atan(|z|/|w|), inclination 2 acos sqrt(w^2 + z^2), RMS over the movement phases.
    x, y, z, w = Rotation.from_matrix(R_est_enu @ np.swapaxes(R_ref, 1, 2)).as_quat().T
    w, z = np.abs(w), np.abs(z)
    sel = movement[ok]
    rms = lambda e: np.degrees(np.sqrt(np.mean(e[sel] ** 2)))  # noqa: E731
    total = rms(2 * np.arccos(np.clip(w, 0, 1)))
    heading = rms(2 * np.arctan(z / w))
    inclination = rms(2 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0, 1)))
    # Measured 1.6 deg total (1.2 heading, 1.0 inclination); VQF scores 3.4 on this trial in
    # benchmarks/broad_accuracy.py. 3 deg leaves room for rounding and platform differences
    # while still failing any real regression (earlier gains scored 3.1, the slow loop's
    # heading error alone 2.4).
    assert total < 3.0, (total, heading, inclination)
    assert inclination < 1.5


def test_beats_madgwick_on_the_three_trials_with_one_default_config():
    """The published Madgwick figure over BROAD is 4.96 deg total RMSE (Mahony 7.49): with its
    defaults, the same for every trial, the estimator must do better on the trials here."""
    from bench.replay_backend import broad_errors_deg, broad_trials, load_broad

    totals = []
    for path in broad_trials(BROAD):
        truth, meas = load_broad(path)
        est = estimator.replay(meas.imu_t_s, meas.gyro_rad_s, meas.accel_m_s2, mag_t_s=meas.mag_t_s, mag_uT=meas.mag_uT)
        totals.append(broad_errors_deg(truth, est)["total"])
    # measured 1.61, 3.70 and 2.42 deg: mean 2.58 (VQF offline 3.47 on the same three)
    assert np.mean(totals) < 4.96, totals
    assert max(totals) < 4.96, totals
