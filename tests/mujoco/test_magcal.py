"""Batch magnetometer calibration: synthetic ellipsoids, the MuJoCo rig, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from bench.magcal import (
    MAX_CONDITION,
    CalibrationError,
    MagCalibration,
    calibrate,
    calibrate_measurements,
    compare_with_injected,
    fit_ellipsoid,
    heading_error_deg,
)

from mujoco_helpers import HARD_IRON_UT, SOFT_IRON

B_UT = 48.4
H = np.array(HARD_IRON_UT)
W = np.array(SOFT_IRON)


def _readings(directions, noise_uT=0.2, seed=0):
    u = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    return (B_UT * u) @ W.T + H + rng.normal(0.0, noise_uT, u.shape)


def _sphere(n, seed=1):
    return np.random.default_rng(seed).normal(size=(n, 3))


@pytest.mark.parametrize("refine", [False, True])
def test_synthetic_ellipsoid_is_recovered(refine):
    cal = calibrate(_readings(_sphere(3000)), B_UT, refine=refine)
    # 3000 samples with 0.2 uT noise on a 48 uT sphere: the centre to a few hundredths of a
    # uT, W^-1 to ~1e-3 relative
    assert np.linalg.norm(cal.hard_iron_uT - H) < 0.05
    W_inv = np.linalg.inv(W)
    assert np.linalg.norm(cal.soft_iron - W_inv) / np.linalg.norm(W_inv) < 2e-3
    np.testing.assert_allclose(cal.soft_iron, cal.soft_iron.T, atol=1e-12)
    assert cal.rms_uT == pytest.approx(0.2, rel=0.15)  # the noise, seen along the radius
    assert cal.coverage == 1.0 and cal.condition_number < 1e3
    corrected = np.linalg.norm(cal.apply(_readings(_sphere(100, seed=5), noise_uT=0.0)), axis=1)
    np.testing.assert_allclose(corrected, B_UT, rtol=2e-3)


def test_rig_tumble_meets_the_calibration_targets(tumble_measurements):
    """The targets on the consumer profile: hard iron within 1 % of the field, soft iron
    within 1 % (relative Frobenius), corrected magnitude RMS at most 1 %."""
    cal = calibrate_measurements(tumble_measurements)
    e = compare_with_injected(cal, tumble_measurements)
    np.testing.assert_allclose(tumble_measurements.meta["injected"]["mag_hard_iron_uT"], H)
    assert e["hard_iron_error_ratio"] < 0.01  # measured 0.02 %
    assert e["soft_iron_error_ratio"] < 0.01  # measured 0.03 %
    assert e["magnitude_rms_ratio"] < 0.01  # measured 0.4 %: the HMC5883L's 0.2 uT noise
    assert cal.field_uT == pytest.approx(np.linalg.norm(tumble_measurements.meta["earth_field_ned_uT"]))


def test_calibration_removes_the_heading_error(tumble_truth, tumble_measurements):
    cal = calibrate_measurements(tumble_measurements)
    before = heading_error_deg(tumble_truth, tumble_measurements)
    after = heading_error_deg(tumble_truth, tumble_measurements, cal)
    assert before["rms_deg"] > 20.0  # 25 uT of hard iron against a 21 uT horizontal field
    assert after["rms_deg"] < 1.5


def test_yaw_only_data_are_refused_saying_what_is_missing():
    # a level sensor turned about the vertical only: the field sweeps a cone about body z
    yaw = np.linspace(0, 4 * np.pi, 800)
    field = np.stack([21.5 * np.cos(yaw), -21.5 * np.sin(yaw), np.full_like(yaw, 43.3)], axis=1)
    m = field @ W.T + H
    with pytest.raises(CalibrationError, match=r"no samples near \+x, -x, \+y, -y, -z: the samples turn about the z axis only; rotate about the x and y axes too"):
        calibrate(m, B_UT)


def test_half_sphere_is_refused_with_its_coverage():
    d = _sphere(3000)
    d = d[d[:, 1] / np.linalg.norm(d, axis=1) > -0.2]  # nothing near -y
    with pytest.raises(CalibrationError, match=r"the readings cover \d+ % of directions .*no samples near -y: rotate about the x or z axis too"):
        calibrate(_readings(d), B_UT)


def test_a_still_sensor_and_too_few_samples_are_refused():
    with pytest.raises(CalibrationError, match="turn the sensor through all orientations"):
        calibrate(_readings(np.tile([[1.0, 0.2, 0.5]], (500, 1))), B_UT)
    with pytest.raises(CalibrationError, match="at least 50"):
        calibrate(_readings(_sphere(20)), B_UT)


def test_calibration_file_round_trips(tmp_path):
    cal = calibrate(_readings(_sphere(1000)), B_UT, source="synthetic")
    back = MagCalibration.load(cal.save(tmp_path / "mag.json"))
    np.testing.assert_array_equal(back.hard_iron_uT, cal.hard_iron_uT)
    np.testing.assert_array_equal(back.soft_iron, cal.soft_iron)
    assert back.rms_uT == cal.rms_uT and back.source == "synthetic" and back.refined
    (tmp_path / "bad.json").write_text('{"kind": "scores"}')
    with pytest.raises(CalibrationError, match="not a mag_calibration file"):
        MagCalibration.load(tmp_path / "bad.json")


def test_readings_without_noise_are_calibrated_exactly():
    """A noise-free sensor (the ideal profile) puts its readings exactly on the ellipsoid, so
    the fit's own quadric is an exact null direction of the design matrix; it is not a sign of
    degenerate readings, and the iron is recovered to rounding."""
    cal = calibrate(_readings(_sphere(3000), noise_uT=0.0), B_UT)
    np.testing.assert_allclose(cal.hard_iron_uT, H, atol=1e-9)
    np.testing.assert_allclose(cal.soft_iron, np.linalg.inv(W), atol=1e-9)
    assert cal.condition_number < 10


def test_readings_near_a_plane_are_ill_conditioned_and_a_tumble_is_not(tumble_measurements):
    # a level circle with the HMC5883L's 0.2 uT of noise: a second quadric (the plane)
    # fits as well as the ellipsoid, so the condition number is the field over the noise
    yaw = np.linspace(0, 2 * np.pi, 2000)
    circle = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
    assert fit_ellipsoid(_readings(circle))[2] > MAX_CONDITION
    assert fit_ellipsoid(tumble_measurements.mag_uT)[2] < 0.1 * MAX_CONDITION
