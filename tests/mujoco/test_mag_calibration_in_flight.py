"""The magnetometer calibration in use: the file loaded by the estimator, heading before and
after on a quadrotor flight of the same sensor unit, and the online offset learner (the
targets on the rig with the consumer profile)."""

from __future__ import annotations

import numpy as np
import pytest

import estimator
import sensors
from bench.estimators import resolve
from bench.magcal import calibrate_measurements, online_hard_iron_uT
from bench.score import errors_of

from mujoco_helpers import CONSUMER_IRON


@pytest.fixture(scope="module")
def calibration_file(tumble_measurements, tmp_path_factory):
    """What ``bench calibrate`` writes from the tumble."""
    return calibrate_measurements(tumble_measurements).save(tmp_path_factory.mktemp("cal") / "mag.json")


def _heading_rms_deg(truth, meas, spec: str) -> float:
    return float(np.degrees(np.sqrt(np.mean(errors_of(truth, resolve(spec)[1](meas)).heading_rad**2))))


def test_the_file_is_applied_by_the_estimator(tumble_measurements, calibration_file):
    cal = calibrate_measurements(tumble_measurements)
    est = resolve(f"dcm:mag_calibration={calibration_file}")[1](tumble_measurements)
    np.testing.assert_array_equal(est.meta["config"]["mag_hard_iron_uT"], cal.hard_iron_uT)
    np.testing.assert_array_equal(est.meta["config"]["mag_soft_iron_matrix"], cal.soft_iron.ravel())


def test_calibration_from_the_rig_cuts_the_heading_error_of_a_quadrotor_flight(quad_truth, calibration_file):
    """The same sensor unit (hard and soft iron) calibrated on the rig, then flown on the
    quadrotor's path (another seed: other noise, biases and tumble)."""
    meas = sensors.simulate(quad_truth, CONSUMER_IRON, 5)
    before = _heading_rms_deg(quad_truth, meas, "dcm")
    after = _heading_rms_deg(quad_truth, meas, f"dcm:mag_calibration={calibration_file}")
    # uncalibrated, 25 uT of hard iron against a 21 uT horizontal field swings the compass by
    # tens of degrees as the quadrotor yaws, until the online learner has the horizontal
    # offset from the first yaw spin, 20 s in (measured 23.1 deg RMS; 23-27 over seeds 5-7)
    assert before > 15.0
    # calibrated, what is left is the estimator's own error through the yaw spins (measured
    # 4.6 deg; 3.3-4.6 over seeds 5-7; quadrotor-path's unit, with the profile's few uT of
    # iron, gets 4.6): at least 2.5 times smaller, and below 6 deg
    assert after < 0.4 * before and after < 6.0


def _online_error_ratio(meas, config) -> float:
    """|learnt - injected hard iron| / B at the end of the recording."""
    _, h_uT = online_hard_iron_uT(meas, config)
    injected = np.asarray(meas.meta["injected"]["mag_hard_iron_uT"])
    return float(np.linalg.norm(h_uT[-1] - injected) / np.linalg.norm(meas.meta["earth_field_ned_uT"]))


def test_online_cancellation_within_2_percent_of_the_field_after_tumbling(tumble_measurements):
    """The target for the online learner alone (no calibration loaded), on the
    fixture's 58 s of tumbling (2 s at rest first): within 2 % of the field (the issue's
    target; measured 0.1-0.7 % after 60 s over rig-tumble.toml seeds 11-16)."""
    config = estimator.DcmConfig(mag_declination_rad=tumble_measurements.meta["mag_declination_rad"])
    assert _online_error_ratio(tumble_measurements, config) < 0.02


def test_online_learner_keeps_a_batch_calibration(tumble_measurements):
    """With the batch calibration loaded the readings are a rotated field but for noise, so
    the learner, asked to run over it (by default it is off there), has nothing to correct
    and must not wander off."""
    base = estimator.DcmConfig(mag_declination_rad=tumble_measurements.meta["mag_declination_rad"],
                               mag_iron_memory_calibrated_s=120.0)
    config = calibrate_measurements(tumble_measurements).configure(base)
    # measured 0.52 % (0.26 uT: the gyro's scale and offset errors over the pairs' turns);
    # the batch fit's own target is 1 %
    assert _online_error_ratio(tumble_measurements, config) < 0.01


def test_a_calibration_turns_the_learner_off_by_default(tumble_measurements):
    cal = calibrate_measurements(tumble_measurements)
    config = cal.configure(estimator.DcmConfig(mag_declination_rad=tumble_measurements.meta["mag_declination_rad"]))
    _, h_uT = online_hard_iron_uT(tumble_measurements, config)
    # nothing learnt on top: the hard iron in use is the calibration's throughout
    np.testing.assert_allclose(h_uT, np.broadcast_to(cal.hard_iron_uT, h_uT.shape), rtol=0, atol=1e-9)
