"""``[sensors] calibration = "rig"``: a real JSBSim flight whose unit was calibrated on the real
MuJoCo rig first; the readings calibrated, the injected errors what the calibration left."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bench.cache import Cache
from bench.estimators import resolve
from bench.imucal import MG
from bench.pipeline import get_measurements, measurements_key
from bench.scenario import ScenarioError, parse_scenario
from bench.score import errors_of


@pytest.fixture(scope="module")
def flights(turn_scenario, turn_truth, tmp_path_factory):
    cache = Cache(tmp_path_factory.mktemp("cache"))
    calibrated = turn_scenario.model_copy(update={"sensors": dataclasses.replace(turn_scenario.sensors, calibration="rig")})
    return {s.sensors.calibration: (s, get_measurements(s, turn_truth, "turn", cache)) for s in (turn_scenario, calibrated)}


def test_the_readings_are_calibrated_and_the_injected_errors_are_what_is_left(flights):
    raw, cal = flights["none"][1], flights["rig"][1]
    inj_raw, inj = raw.meta["injected"], cal.meta["injected"]
    # the consumer part: offsets up to 50 mg and gains off by up to 3 % and 2 % cross-axis;
    # the rig's regression leaves its noise, 1e-4 on the gains and a few hundredths of a mg
    assert np.max(np.abs(np.asarray(inj_raw["accel_gain_matrix"]) - np.eye(3))) > 0.005
    assert np.max(np.abs(np.asarray(inj["accel_gain_matrix"]) - np.eye(3))) < 1e-3
    assert np.max(np.abs(np.asarray(inj["gyro_gain_matrix"]) - np.eye(3))) < 5e-4
    # what is left of the offset: the calibration's error and the drift since the rig's run
    # (0.5 mg/K at most, a 5 K warm-up: 2.5 mg), against the raw offset of tens of mg
    assert np.linalg.norm(raw.injected_accel_bias_m_s2[0]) > 10 * MG
    assert np.linalg.norm(cal.injected_accel_bias_m_s2, axis=1).max() < 3 * MG
    # the compass: the ellipsoid fit's residual, under 1 % of the iron
    assert np.linalg.norm(inj["mag_hard_iron_uT"]) < 0.01 * np.linalg.norm(inj_raw["mag_hard_iron_uT"])
    np.testing.assert_allclose(inj["mag_soft_iron"], np.eye(3), atol=0.005)
    assert cal.meta["calibration"]["imu"]["source"].startswith("rig-gimbal.toml seed 7")



def test_the_readings_are_what_the_residuals_say(flights, turn_truth):
    for name, (_, meas) in flights.items():
        level = meas.imu_t_s < 2.0
        f = turn_truth.at("specific_force_body_m_s2", meas.imu_t_s[level])
        left = meas.accel_m_s2[level].mean(axis=0) - f.mean(axis=0) - meas.injected_accel_bias_m_s2[level].mean(axis=0)
        if name == "none":  # the raw gains' error on the 1 g of level flight, beyond the offset
            assert np.linalg.norm(left) > 5 * MG
        else:  # the residual gains (1e-4 of 1 g) and 2 s of noise (0.4 mg) and quantisation
            assert np.linalg.norm(left) < 2 * MG


def test_every_estimator_is_given_the_calibrated_readings(flights, turn_truth):
    rms = {}
    for name, (_, meas) in flights.items():
        level = (meas.imu_t_s > 3.0) & (meas.imu_t_s < 10.0)  # level flight before the turn, after start-up
        for spec in ("dcm", "vqf"):
            incl = errors_of(turn_truth, resolve(spec)[1](meas)).inclination_rad[level]
            rms[name, spec] = float(np.degrees(np.sqrt(np.mean(incl**2))))
    # the accelerometer's offset and cross-axis tilt the vertical every filter takes from it
    # (3.1 deg for the DCM, 3.5 for VQF with this unit); calibrated, what is left is each
    # filter's own error (0.35 and 0.45 deg): 1 deg and a third leave room
    for spec in ("dcm", "vqf"):
        assert rms["rig", spec] < min(1.0, rms["none", spec] / 3)


def test_calibration_has_its_own_cache_key(flights):
    (raw_s, _), (cal_s, _) = flights["none"], flights["rig"]
    assert measurements_key(raw_s, "turn") != measurements_key(cal_s, "turn")


def test_the_setting_is_checked():
    text = '[meta]\nname = "x"\nduration_s = 10\n[initial]\nlat_deg = 47\nlon_deg = 8\nalt_m = 500\nairspeed_m_s = 50\n'
    with pytest.raises(ScenarioError, match=r"sensors.calibration = 'factory': must be one of none, rig"):
        parse_scenario(text + '[sensors]\ncalibration = "factory"\n', "x.toml")
    replay = ('[meta]\nname = "r"\n[vehicle]\nbackend = "replay"\n[replay]\nformat = "broad"\npath = "t.mat"\n'
              '[sensors]\ncalibration = "rig"\n')
    with pytest.raises(ScenarioError, match=r"sensors.calibration = 'rig': a recording's readings are as logged"):
        parse_scenario(replay, "r.toml")
