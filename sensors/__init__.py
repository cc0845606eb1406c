"""The sensor layer: Truth in, Measurements out; pure numpy, vectorised, seeded.

``simulate(truth, settings, seed)`` turns a Truth into the streams of an IMU (gyro and
accelerometer), magnetometer, barometer and GNSS receiver, each at its own rate, with the
error terms of the parts a ``SensorSettings`` names (see ``sensors.profiles`` for the
datasheet figures and ``sensors.settings`` for what a scenario sets). Every error term draws
from its own random stream keyed by the seed and the term's name (``sensors.noise.stream``),
so adding a term or a sensor never changes another's noise; the same seed gives bit-identical
Measurements. The true value of every injected error is kept with the Measurements
(``injected_*`` fields per sample, constants in ``meta['injected']``).
"""

from __future__ import annotations

import datetime as dt
import math

import numpy as np

from contracts import Measurements, Truth

from .barometer import simulate_baro
from .gps import simulate_gps
from .imu import simulate_imu
from .magnetometer import earth_field_ned_uT, simulate_mag
from .profiles import PRESETS, PROFILES, SensorProfile, resolve
from .sampling import board_delta_t_k, check_rate, sample_indices, truth_rate_hz
from .settings import MagDisturbance, Overrides, Parts, SensorSettings, Temperature, Vibration


def simulate(
    truth: Truth,
    settings: SensorSettings | str = SensorSettings(),
    seed: int = 0,
    date: dt.date | None = None,
) -> Measurements:
    """All sensor streams of a Truth.

    ``settings`` is a SensorSettings (or, as a shorthand, a preset name, with ``date`` for the
    magnetic model). Raises ValueError naming the settings field for a value the Truth cannot
    support (a rate above the Truth rate).
    """
    if isinstance(settings, str):
        settings = SensorSettings(profile=settings, **({"date": date} if date is not None else {}))
    elif date is not None and date != settings.date:
        raise ValueError(f"simulate: date {date} given besides settings.date {settings.date}; set one")
    profile = resolve(settings)
    t = truth.t_s
    fs = truth_rate_hz(t)
    t0, air0 = float(t[0]), float(truth.temperature_k[0])
    origin = (truth.meta["origin_lat_deg"], truth.meta["origin_lon_deg"], truth.meta["origin_alt_m"])

    imu = simulate_imu(truth, profile.gyro, profile.accel, settings, seed)

    check_rate("sensors.overrides.mag.rate_hz", profile.mag.rate_hz, fs)
    field = earth_field_ned_uT(*origin, settings.date)
    mi = sample_indices(t, profile.mag.rate_hz, fs)
    mag = simulate_mag(t[mi], truth.R_body_to_ned[mi], truth.throttle[mi], t0, field, profile.mag, settings.mag_disturbances, seed)

    check_rate("sensors.overrides.baro.rate_hz", profile.baro.rate_hz, fs)
    bi = sample_indices(t, profile.baro.rate_hz, fs)
    baro_dT = board_delta_t_k(t[bi], truth.temperature_k[bi], t0, air0, settings.temperature)
    baro = simulate_baro(truth.static_pressure_pa[bi], baro_dT, profile.baro, seed)

    check_rate("sensors.overrides.gps.rate_hz", profile.gps.rate_hz, fs)
    gi = sample_indices(t, profile.gps.rate_hz, fs)
    gps = simulate_gps(
        t[gi], truth.pos_ned_m[gi], truth.vel_ned_m_s[gi], truth.R_body_to_ned[gi], truth.omega_body_rad_s[gi],
        origin, profile.gps, settings.gps_antenna_m, settings.gps_outages, seed,
    )

    injected = {**imu["meta"], **mag["meta"], **baro["meta"], **gps["meta"]}
    return Measurements(
        imu_t_s=imu["t_s"],
        gyro_rad_s=imu["gyro_rad_s"],
        accel_m_s2=imu["accel_m_s2"],
        mag_t_s=t[mi],
        mag_uT=mag["mag_uT"],
        mag_throttle=np.clip(truth.throttle[mi], 0.0, 1.0),
        baro_t_s=t[bi],
        baro_pressure_pa=baro["pressure_pa"],
        gps_t_s=gps["t_s"],
        gps_available_t_s=gps["available_t_s"],
        gps_pos_ned_m=gps["pos_ned_m"],
        gps_vel_ned_m_s=gps["vel_ned_m_s"],
        injected_gyro_bias_rad_s=imu["gyro_bias_rad_s"],
        injected_accel_bias_m_s2=imu["accel_bias_m_s2"],
        imu_temperature_k=imu["temperature_k"],
        gps_fix_type=gps["fix_type"],
        gps_lat_deg=gps["lat_deg"],
        gps_lon_deg=gps["lon_deg"],
        gps_alt_m=gps["alt_m"],
        gps_speed_m_s=gps["speed_m_s"],
        gps_course_rad=gps["course_rad"],
        gps_climb_m_s=gps["climb_m_s"],
        gps_h_acc_m=gps["h_acc_m"],
        gps_v_acc_m=gps["v_acc_m"],
        gps_s_acc_m_s=gps["s_acc_m_s"],
        injected_mag_offset_uT=mag["offset_uT"],
        injected_mag_disturbance_ned_uT=mag["disturbance_ned_uT"],
        injected_baro_offset_pa=baro["offset_pa"],
        injected_gps_pos_error_ned_m=gps["pos_error_ned_m"],
        meta={
            "seed": int(seed),
            "profile": profile.name,
            "parts": profile.parts,
            "date": settings.date.isoformat(),
            "earth_field_ned_uT": field.tolist(),
            "mag_declination_rad": math.atan2(field[1], field[0]),
            "origin_lat_deg": origin[0],
            "origin_lon_deg": origin[1],
            "origin_alt_m": origin[2],
            "imu_rate_hz": imu["rate_hz"],
            "mag_rate_hz": profile.mag.rate_hz,
            "baro_rate_hz": profile.baro.rate_hz,
            "gps_rate_hz": profile.gps.rate_hz,
            "gps_delay_s": profile.gps.latency_s,
            # an ideal gyro (range infinite) never clips
            **({"gyro_range_rad_s": profile.gyro.range_rad_s} if math.isfinite(profile.gyro.range_rad_s) else {}),
            "injected": injected,
        },
    )


__all__ = [
    "MagDisturbance",
    "Overrides",
    "PRESETS",
    "PROFILES",
    "Parts",
    "SensorProfile",
    "SensorSettings",
    "Temperature",
    "Vibration",
    "simulate",
]
