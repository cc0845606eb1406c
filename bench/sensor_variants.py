"""Scenario variants with single sensor figures changed, as a sensor sweep runs them.

A figure is named ``sensors.KIND.FIELD`` for a part's figure (KIND one of gyro, accel, mag,
baro, gps; FIELD a number of ``sensors.profiles.GyroProfile``, ``AccelProfile``, ...), which
replaces the scenario's own part's value as a ``[sensors.overrides.KIND]`` entry would; or
``sensors.FIELD``, ``sensors.temperature.FIELD``, ``sensors.vibration.FIELD`` for a number of
the ``[sensors]`` table itself (``sensors.imu_lpf_hz``). Two figures of that table take a name
instead: ``sensors.profile`` (a preset of ``sensors.profiles.PRESETS``) and
``sensors.calibration`` (``none`` or ``rig``), so a sweep can show what a better part or a
calibration before the flight buys in each scenario.

A variant is the scenario under the name ``NAME@FIGURE=VALUE[,...]``
(``smoke-short@sensors.gyro.noise_density_rad_s_rt_hz=0.0001``), so its results have their
own folder, and its Measurements their own cache key (which hashes the sensor settings); the
flight does not depend on the sensors and is shared by every variant.
"""

from __future__ import annotations

import dataclasses

from sensors.profiles import (
    PRESETS,
    SENSOR_KINDS,
    AccelProfile,
    BaroProfile,
    GpsProfile,
    GyroProfile,
    MagProfile,
)
from sensors.settings import CALIBRATIONS, SensorSettings, Temperature, Vibration

from .scenario import Scenario

PREFIX = "sensors."
Value = float | str  # a number, or the name a choice figure takes
Point = tuple[tuple[str, Value], ...]  # (figure name, value) pairs, in sweep order

_PARTS = {"gyro": GyroProfile, "accel": AccelProfile, "mag": MagProfile, "baro": BaroProfile, "gps": GpsProfile}
_TABLES = {"": SensorSettings, "temperature": Temperature, "vibration": Vibration}
_CHOICES = {"profile": tuple(PRESETS), "calibration": CALIBRATIONS}  # [sensors] fields that take a name


def _numbers(cls) -> list[str]:
    """The plain-number fields of a profile or settings dataclass (not names, vectors, tables)."""
    return [f.name for f in dataclasses.fields(cls) if f.type in ("float", float)]


def _split(name: str) -> tuple[str | None, str]:
    """``sensors.gyro.x`` -> ("gyro", "x"); ``sensors.imu_lpf_hz`` -> ("", "imu_lpf_hz"); None: no such shape."""
    parts = name.removeprefix(PREFIX).split(".")
    if not name.startswith(PREFIX) or len(parts) > 2:
        return None, parts[-1]
    return (parts[0] if len(parts) == 2 else ""), parts[-1]


def choices(name: str) -> tuple[str, ...] | None:
    """The names a choice figure (``sensors.profile``, ``sensors.calibration``) takes; None
    for a number."""
    table, field = _split(name)
    return _CHOICES.get(field) if table == "" else None


def format_value(value: Value) -> str:
    """A value as folder names and reports show it: numbers to 6 digits, names as they are."""
    return value if isinstance(value, str) else f"{value:.6g}"


def check_name(name: str) -> None:
    """Raise ValueError, naming the figures there are, when ``name`` is none of them."""
    table, field = _split(name)
    if table not in _PARTS and table not in _TABLES:
        known = ", ".join(f"{PREFIX}{t}.FIELD" for t in (*SENSOR_KINDS, "temperature", "vibration"))
        raise ValueError(f"{name}: not a sensor figure; expected {PREFIX}FIELD or one of {known}")
    known = _numbers(_PARTS[table] if table in _PARTS else _TABLES[table]) + (list(_CHOICES) if table == "" else [])
    if field not in known:
        where = f"{PREFIX}{table}." if table else PREFIX
        raise ValueError(f"{name}: no such sensor figure; {where}FIELD takes: {', '.join(known)}")


def with_figure(settings: SensorSettings, name: str, value: Value) -> SensorSettings:
    """The settings with one figure replaced; ValueError (naming the field) when out of range."""
    table, field = _split(name)
    if table in _PARTS:
        over = settings.overrides
        return dataclasses.replace(settings, overrides=dataclasses.replace(over, **{table: {**getattr(over, table), field: value}}))
    if table:
        return dataclasses.replace(settings, **{table: dataclasses.replace(getattr(settings, table), **{field: value})})
    return dataclasses.replace(settings, **{field: value})


def point_label(point: Point) -> str:
    return ",".join(f"{name}={format_value(value)}" for name, value in point)


def variant_name(scenario_name: str, point: Point) -> str:
    return f"{scenario_name}@{point_label(point)}" if point else scenario_name


def variant(scenario: Scenario, point: Point) -> Scenario:
    """The scenario with the point's sensor figures and the variant's name."""
    if not point:
        return scenario
    if scenario.vehicle.backend == "replay":
        raise ValueError(f"{scenario.meta.name}: replays recorded readings; it has no simulated sensors to vary")
    settings = scenario.sensors
    for name, value in point:
        settings = with_figure(settings, name, value)
    meta = scenario.meta.model_copy(update={"name": variant_name(scenario.meta.name, point)})
    return scenario.model_copy(update={"sensors": settings, "meta": meta})
