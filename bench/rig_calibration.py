"""``[sensors] calibration = "rig"``: the flight controller calibrated on the rig before the flight.

Every flight controller's set-up calibrates the compass and the accelerometer before the
first flight (ArduPilot will not arm without). With this setting the pipeline does what a
user does with ``bench calibrate``: it flies the calibration rig's gimbal programme with the
scenario's own sensor unit (its sensors table and seed) at the scenario's place, fits the
compass (``bench.magcal``) and the IMU (``bench.imucal``) there, and hands every estimator
the readings its sensor driver would: calibrated. The injected errors the scores compare
with become what the calibration left of them (its own error, and the drift since).

The flight's own Truth is never used: the rig's motion is its encoders'.
"""

from __future__ import annotations

import dataclasses
import functools
import sys

import numpy as np

from contracts import Measurements

from . import imucal, mag_motor, magcal
from .magcal import MagCalibration, calibrate_measurements

RIG_SCENARIO = "rig-gimbal.toml"
CODE = (sys.modules[__name__], imucal, mag_motor, magcal)  # what calibrated Measurements depend on besides the flight


@functools.lru_cache(maxsize=1)
def _shipped_rig():
    """The shipped gimbal programme's scenario, parsed once (a Scenario is immutable)."""
    from .scenario import load_scenario, shipped_scenarios_dir

    return load_scenario(shipped_scenarios_dir() / RIG_SCENARIO)[0]


def rig_scenario(scenario):
    """The shipped gimbal programme flown with ``scenario``'s sensor unit at its place."""
    rig = _shipped_rig()
    place = {"lat_deg": scenario.initial.lat_deg, "lon_deg": scenario.initial.lon_deg, "alt_m": scenario.initial.alt_m}
    return rig.model_copy(update={
        "meta": rig.meta.model_copy(update={"seed": scenario.meta.seed}),
        "initial": rig.initial.model_copy(update=place),
        "sensors": dataclasses.replace(scenario.sensors, calibration="none", gps_outages=(), mag_disturbances=()),
    })


def calibrations_for(scenario, cache) -> tuple[MagCalibration, imucal.ImuCalibration]:
    """The compass and IMU calibrations of ``scenario``'s unit, fitted on the rig (cached flight)."""
    from .pipeline import get_measurements, get_truth

    rig = rig_scenario(scenario)
    truth, key, _ = get_truth(rig, cache)
    meas = get_measurements(rig, truth, key, cache)
    source = f"{RIG_SCENARIO} seed {rig.meta.seed}"
    return calibrate_measurements(meas, source=source), imucal.fit(meas, truth, source=source)


def calibrated(meas: Measurements, mag: MagCalibration, imu: imucal.ImuCalibration) -> Measurements:
    """The readings a calibrated sensor driver passes on, with the injected errors as the
    calibration left them: offsets through the corrections, gain matrices multiplied by them."""
    out = imu.apply(meas)
    W, Ma, Mg = mag.soft_iron, imu.accel_matrix, imu.gyro_matrix
    # an injected offset goes through the correction as a reading of it would
    biases = imu.apply(dataclasses.replace(meas, accel_m_s2=meas.injected_accel_bias_m_s2,
                                           gyro_rad_s=meas.injected_gyro_bias_rad_s))
    throttle = mag.throttle_for(meas)
    changes = {
        "mag_uT": mag.apply(meas.mag_uT, throttle),
        "injected_accel_bias_m_s2": biases.accel_m_s2,
        "injected_gyro_bias_rad_s": biases.gyro_rad_s,
    }
    if meas.injected_mag_offset_uT is not None:
        changes["injected_mag_offset_uT"] = mag.apply(meas.injected_mag_offset_uT, throttle)
    inj = dict(meas.meta.get("injected", {}))
    if "accel_gain_matrix" in inj:
        inj.update(
            accel_gain_matrix=(Ma @ np.asarray(inj["accel_gain_matrix"])).tolist(),
            accel_turn_on_bias_m_s2=(Ma @ (np.asarray(inj["accel_turn_on_bias_m_s2"]) - imu.accel_offset_m_s2)).tolist(),
            accel_temp_coeff_m_s2_k=(Ma @ (np.asarray(inj["accel_temp_coeff_m_s2_k"]) - imu.accel_temp_coeff_m_s2_k)).tolist(),
            gyro_gain_matrix=(Mg @ np.asarray(inj["gyro_gain_matrix"])).tolist(),
            gyro_turn_on_bias_rad_s=(Mg @ np.asarray(inj["gyro_turn_on_bias_rad_s"])).tolist(),
            gyro_temp_coeff_rad_s_k=(Mg @ (np.asarray(inj["gyro_temp_coeff_rad_s_k"]) - imu.gyro_temp_coeff_rad_s_k)).tolist(),
        )
    if "mag_hard_iron_uT" in inj:
        inj.update(
            mag_hard_iron_uT=mag.apply(inj["mag_hard_iron_uT"]).tolist(),
            mag_soft_iron=(W @ np.asarray(inj["mag_soft_iron"])).tolist(),
            mag_interference_uT_full_throttle=(
                W @ (np.asarray(inj["mag_interference_uT_full_throttle"]) - mag.motor_uT)).tolist(),
        )
    meta = {**meas.meta, "injected": inj, "calibration": {"mag": mag.to_dict(), "imu": imu.to_dict()}}
    return dataclasses.replace(out, **changes, meta=meta)
