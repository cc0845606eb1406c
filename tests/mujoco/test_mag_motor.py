"""The compass-motor calibration: the rig's gimbal programme with its motor run-up, flown in
MuJoCo, gives back the unit's injected interference, and the driver takes it off."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from mujoco_helpers import CONSUMER_IRON, ORIGIN

import sensors
from bench import mag_motor
from bench.magcal import CalibrationError, MagCalibration, calibrate, calibrate_measurements
from bench.mujoco_backend import MujocoError, fly_mujoco
from bench.scenario import ScenarioError, parse_scenario, shipped_scenarios_dir

SEED = 4
RUN_UP_S = 8.0


@pytest.fixture(scope="module")
def run_up_truth():
    """The gimbal programme without its rest (49.5 s of turns), 1 s held level, the 8 s run-up
    (50.5..58.5 s), 4.5 s after."""
    table = {"model": "calibration_rig", "programme": "gimbal", "rest_s": 0.0, "motor_run_up_s": RUN_UP_S}
    return fly_mujoco(table, 63.0, 0, ORIGIN, truth_rate_hz=250.0)


@pytest.fixture(scope="module")
def run_up_measurements(run_up_truth):
    return sensors.simulate(run_up_truth, CONSUMER_IRON, SEED)


def test_the_run_up_is_a_phase_of_still_rig_and_sweeping_throttle(run_up_truth):
    (phase,) = [p for p in run_up_truth.meta["phases"] if p["name"] == "motor-run-up"]
    inside = (run_up_truth.t_s > phase["start_s"]) & (run_up_truth.t_s < phase["end_s"])
    assert phase["end_s"] - phase["start_s"] == RUN_UP_S
    # sin^2: 0 to 1 and back; the motor stopped everywhere else
    assert run_up_truth.throttle[inside].max() > 0.999 and np.all(run_up_truth.throttle[~inside] == 0.0)
    # held: the computed-torque controller keeps the gimbal to well under a millidegree a second
    assert np.degrees(np.abs(run_up_truth.omega_body_rad_s[inside]).max()) < 1e-3


def test_the_measurements_carry_the_throttle_of_each_mag_reading(run_up_truth, run_up_measurements):
    m = run_up_measurements
    np.testing.assert_array_equal(m.mag_throttle, np.interp(m.mag_t_s, run_up_truth.t_s, run_up_truth.throttle))


def test_the_fit_recovers_the_injected_interference(run_up_measurements):
    fit = mag_motor.fit_motor(run_up_measurements.mag_t_s, run_up_measurements.mag_uT, run_up_measurements.mag_throttle)
    injected = np.asarray(run_up_measurements.meta["injected"]["mag_interference_uT_full_throttle"])
    # 1 uT at full throttle (the consumer installation); 0.2 uT noise on some 600 readings
    # against the throttle's spread (sin^2 has variance 1/8): 0.025 uT per axis, four times that
    assert np.linalg.norm(injected) == pytest.approx(1.0)
    np.testing.assert_allclose(fit.interference_uT, injected, atol=0.1)
    # a still unit leaves only the noise about the lines
    assert fit.rms_uT < 1.2 * fit.noise_uT


def test_the_calibration_holds_the_motor_and_takes_it_off(run_up_truth, run_up_measurements, tmp_path):
    cal = calibrate_measurements(run_up_measurements)
    inj = run_up_measurements.meta["injected"]
    np.testing.assert_allclose(cal.motor_uT, inj["mag_interference_uT_full_throttle"], atol=0.1)
    np.testing.assert_allclose(cal.hard_iron_uT, inj["mag_hard_iron_uT"], atol=0.1)  # the ellipsoid fit's usual 0.1 uT
    # the unit held still: corrected with the throttle, the readings near full throttle read
    # what those with the motor stopped read, to the means' noise (0.2 uT over some 100 and
    # 300 readings: 0.03 uT); without it they differ by the whole interference, 1 uT
    m = run_up_measurements
    (phase,) = [p for p in run_up_truth.meta["phases"] if p["name"] == "motor-run-up"]
    full = m.mag_throttle > 0.9
    stopped = (m.mag_throttle == 0.0) & (m.mag_t_s > phase["start_s"] - 0.9)  # held level, before and after
    corrected = cal.apply(m.mag_uT, m.mag_throttle)
    assert np.count_nonzero(full) > 50 and np.count_nonzero(stopped) > 200
    assert np.linalg.norm(corrected[full].mean(axis=0) - corrected[stopped].mean(axis=0)) < 0.1
    raw = cal.apply(m.mag_uT)
    assert np.linalg.norm(raw[full].mean(axis=0) - raw[stopped].mean(axis=0)) > 0.8
    loaded = MagCalibration.load(cal.save(tmp_path / "mag.json"))
    np.testing.assert_array_equal(loaded.motor_uT, cal.motor_uT)
    assert loaded.motor_rms_uT == cal.motor_rms_uT


def test_a_file_from_before_the_motor_fit_loads_without_motor(run_up_measurements, tmp_path):
    doc = calibrate_measurements(run_up_measurements).to_dict()
    del doc["motor_uT_full_throttle"], doc["quality"]["motor_rms_uT"]
    path = tmp_path / "old.json"
    path.write_text(json.dumps(doc))
    old = MagCalibration.load(path)
    assert np.all(old.motor_uT == 0.0)
    m = np.array([[20.0, 1.0, 40.0]])
    np.testing.assert_array_equal(old.apply(m, np.array([1.0])), old.apply(m))


def test_a_unit_that_moves_in_the_run_up_is_refused(run_up_measurements):
    m = run_up_measurements
    running = m.mag_throttle > mag_motor.RUNNING_THROTTLE
    # a turn of 5 deg half-way through: the field's readings step by 4.2 uT
    step = np.where(m.mag_t_s > m.mag_t_s[running].mean(), 4.2, 0.0)[:, None] * np.array([0.0, 1.0, 0.0])
    moved = dataclasses.replace(m, mag_uT=m.mag_uT + running[:, None] * step)
    with pytest.raises(CalibrationError, match=r"motor run-up at \d+\.\d\.\.\d+\.\d s: .* hold the unit still"):
        calibrate_measurements(moved)


def test_a_motor_running_from_the_start_is_no_run_up():
    # a flight: running from the first reading to the last, or for longer than a run-up
    t = np.arange(0.0, 300.0, 0.1)
    assert mag_motor.find_run_up(t, np.full_like(t, 0.7)) is None
    assert mag_motor.find_run_up(t, np.where((t > 10) & (t < 200), 0.7, 0.0)) is None
    # too little throttle to tell a slope from the noise
    assert mag_motor.find_run_up(t, np.where((t > 10) & (t < 20), 0.3, 0.0)) is None
    i0, i1 = mag_motor.find_run_up(t, np.where((t > 10) & (t < 20), 0.8, 0.0))
    # the margin to within a reading (0.1 s)
    assert t[i0] == pytest.approx(10.1 - mag_motor.MARGIN_S, abs=0.11)
    assert t[i1 - 1] == pytest.approx(19.9 + mag_motor.MARGIN_S, abs=0.11)


def test_no_throttle_means_no_motor_term(run_up_measurements):
    cal = calibrate_measurements(dataclasses.replace(run_up_measurements, mag_throttle=None))
    assert np.all(cal.motor_uT == 0.0) and np.isnan(cal.motor_rms_uT)


def test_throttles_that_do_not_match_the_readings_are_named(run_up_measurements):
    m = run_up_measurements
    with pytest.raises(CalibrationError, match=r"mag_throttle has 10 values for \d+ magnetometer readings"):
        calibrate_measurements(dataclasses.replace(m, mag_throttle=m.mag_throttle[:10]))
    with pytest.raises(CalibrationError, match=r"mag_throttle = 99\.99\d*: a throttle is a fraction, 0\.\.1"):
        calibrate_measurements(dataclasses.replace(m, mag_throttle=100.0 * m.mag_throttle))  # logged in percent
    cal = calibrate_measurements(m)
    with pytest.raises(ValueError, match=r"mag_throttle has shape \(10,\)"):
        cal.apply(m.mag_uT, m.mag_throttle[:10])


def test_a_malformed_motor_term_is_refused_by_name(run_up_measurements, tmp_path):
    doc = calibrate_measurements(run_up_measurements).to_dict()
    doc["motor_uT_full_throttle"] = [1.0, "x"]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=r"bad.json: motor_uT_full_throttle"):
        MagCalibration.load(path)


def test_an_iron_only_file_is_strict_json(tmp_path):
    # without a run-up the motor's residual figure is unknown; strict JSON has no NaN for it
    t = np.arange(0.0, 10.0, 0.01)
    u = np.stack([np.cos(7 * t) * np.cos(3 * t), np.sin(7 * t) * np.cos(3 * t), np.sin(3 * t)], axis=1)
    cal = calibrate(48.0 * u + [5.0, -3.0, 2.0], 48.0)
    text = cal.save(tmp_path / "mag.json").read_text()
    json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in the file"))
    assert np.isnan(MagCalibration.load(tmp_path / "mag.json").motor_rms_uT)


def test_the_driver_refuses_a_throttle_out_of_range_and_warns_without_one(run_up_measurements):
    m = run_up_measurements
    cal = calibrate_measurements(m)
    with pytest.raises(ValueError, match=r"mag_throttle = 55\.0: a throttle is a fraction, 0\.\.1"):
        cal.apply(m.mag_uT, np.full(len(m.mag_uT), 55.0))  # a throttle logged in percent
    with pytest.raises(ValueError, match=r"mag_throttle = nan"):
        cal.apply(m.mag_uT, np.full(len(m.mag_uT), np.nan))
    with pytest.warns(UserWarning, match=r"carry no throttle \(mag_throttle\), so the motor's interference stays"):
        assert cal.throttle_for(dataclasses.replace(m, mag_throttle=None)) is None


def test_a_programme_too_short_for_its_run_up_is_refused():
    table = {"model": "calibration_rig", "programme": "gimbal", "rest_s": 0.0, "motor_run_up_s": RUN_UP_S}
    too_short = r"motor_run_up_s = 8\.0: the run-up ends at 58\.5 s .* make duration_s at least 59\.5"
    with pytest.raises(MujocoError, match=too_short):
        fly_mujoco(table, 59.0, 0, ORIGIN, truth_rate_hz=250.0)
    # the scenario names its file; the shipped one, 63 s, holds it
    text = (shipped_scenarios_dir() / "rig-gimbal.toml").read_text()
    with pytest.raises(ScenarioError, match=r"short\.toml.*motor_run_up_s = 8\.0: the run-up ends at 61\.5 s"):
        parse_scenario(text.replace("duration_s = 63", "duration_s = 58"), "short.toml")
    parse_scenario(text.replace("duration_s = 63", "duration_s = 20"), "prefix.toml")  # ends before the run-up
