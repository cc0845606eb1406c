"""Compass-motor interference: the field the motor's current adds, fitted from a run-up.

The current of a motor (or an alternator) near the compass makes a field fixed in body axes
and proportional to the current, which the throttle sets: a reading gains ``throttle * i``
(``sensors.magnetometer``). The hard- and soft-iron fit cannot see it: its turns are made
with the motor stopped. Held still while the throttle runs up to full and back (ArduPilot's
compassmot; the gimbal programme's ``motor_run_up_s``), the readings change by that term
alone, and a straight line of each axis against the throttle gives i. The compass driver
then takes ``throttle * i`` off every raw reading, before the hard and soft iron.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

RUNNING_THROTTLE = 0.02  # above this the motor counts as running
MIN_THROTTLE_SPAN = 0.5  # a run-up reaches at least this far above its lowest throttle: less gives mostly noise
MAX_RUN_UP_S = 120.0  # longer stretches of running motor are flights, not run-ups
# readings with the motor stopped on either side anchor each line's intercept; the gimbal
# programme holds the rig still this long before the run-up and needs as long after it
MARGIN_S = 1.0
# A still unit leaves its lines only its noise (three parameters an axis among hundreds of
# readings take almost none of it). Twice the noise RMS takes a systematic part of sqrt(3)
# times it, 0.35 uT for the HMC5883L: the unit turned by 0.4 deg throughout the run-up.
MAX_RESIDUAL_OVER_NOISE = 2.0
STILL_RESIDUAL_UT = 0.05  # readings this close to their lines are still whatever their noise (a noise-free unit)


@dataclasses.dataclass(frozen=True)
class MotorFit:
    interference_uT: np.ndarray  # (3,), raw sensor axes: the field added at full throttle
    rms_uT: float  # of the readings about their lines
    noise_uT: float  # the readings' own noise, from successive differences of those residuals


def check_throttle(throttle: np.ndarray) -> None:
    """ValueError naming the worst of ``throttle`` (NaN first) unless every one is within
    0..1: a throttle logged in percent would scale the interference by 100."""
    bad = throttle[~((throttle >= 0.0) & (throttle <= 1.0))]  # NaN fails both
    if len(bad):
        worst = math.nan if np.isnan(bad).any() else float(bad[np.argmax(np.abs(bad - 0.5))])
        raise ValueError(f"mag_throttle = {worst!r}: a throttle is a fraction, 0..1")


def without_interference(mag_uT: np.ndarray, throttle: np.ndarray, interference_uT: np.ndarray) -> np.ndarray:
    """Raw readings (N, 3) with ``throttle`` (N,) x the interference at full throttle taken
    off; ValueError naming mag_throttle where it is not one value 0..1 per reading."""
    m, thr = np.asarray(mag_uT, dtype=np.float64), np.asarray(throttle, dtype=np.float64)
    if thr.shape != m.shape[:1]:
        raise ValueError(f"mag_throttle has shape {thr.shape}, the magnetometer readings {m.shape}: "
                         "one throttle per reading")
    check_throttle(thr)
    return m - thr[:, None] * interference_uT


def find_run_up(t_s: np.ndarray, throttle: np.ndarray) -> tuple[int, int] | None:
    """The index range [i0, i1) of the run-up, with MARGIN_S of stopped motor on either side:
    the stretch of running motor that starts and ends stopped within the readings, lasts at
    most MAX_RUN_UP_S and sweeps the widest throttle range, at least MIN_THROTTLE_SPAN. None
    when there is none."""
    t, thr = np.asarray(t_s, dtype=np.float64), np.asarray(throttle, dtype=np.float64)
    running = np.concatenate([[False], thr > RUNNING_THROTTLE, [False]])
    edges = np.flatnonzero(np.diff(running.astype(np.int8)))
    best, best_span = None, MIN_THROTTLE_SPAN
    for start, end in zip(edges[::2], edges[1::2]):  # running over [start, end)
        if start == 0 or end == len(t) or t[end - 1] - t[start] > MAX_RUN_UP_S:
            continue  # running from the first or to the last reading: not bounded by a stopped motor
        span = float(np.max(thr[start:end]) - np.min(thr[start - 1:end + 1]))
        if span >= best_span:
            best, best_span = (start, end), span
    if best is None:
        return None
    i0 = int(np.searchsorted(t, t[best[0]] - MARGIN_S))
    i1 = int(np.searchsorted(t, t[best[1] - 1] + MARGIN_S, side="right"))
    return i0, i1


def fit_motor(t_s: np.ndarray, mag_uT: np.ndarray, throttle: np.ndarray) -> MotorFit | None:
    """The interference at full throttle from the readings' run-up (``find_run_up``), None
    when they hold none. Each axis is fitted as c + i throttle + d t (d takes a slow drift of
    the field, the sensor's temperature). ValueError when the readings leave their lines by
    more than MAX_RESIDUAL_OVER_NOISE times their noise (the unit did not hold still), or
    the throttles do not match the readings or lie outside 0..1."""
    t, m, thr = (np.asarray(a, dtype=np.float64) for a in (t_s, mag_uT, throttle))
    if not (len(t) == len(m) == len(thr)):
        raise ValueError(f"mag_throttle has {len(thr)} values for {len(m)} magnetometer readings at {len(t)} times")
    ok = np.isfinite(t) & np.isfinite(thr) & np.all(np.isfinite(m), axis=1)
    t, m, thr = t[ok], m[ok], thr[ok]
    check_throttle(thr)
    found = find_run_up(t, thr)
    if found is None:
        return None
    i0, i1 = found
    tt, mm, th = t[i0:i1], m[i0:i1], thr[i0:i1]
    A = np.column_stack([np.ones_like(th), th, tt - tt[0]])
    coef, *_ = np.linalg.lstsq(A, mm, rcond=None)
    residual = mm - A @ coef
    rms = float(np.sqrt(np.mean(np.sum(residual**2, axis=1)) / 3))
    # white noise: a difference of successive residuals has twice its variance; a turn of the
    # unit, slow beside the sample rate, hardly shows in them
    noise = float(np.sqrt(np.mean(np.sum(np.diff(residual, axis=0) ** 2, axis=1)) / 6))
    if rms > max(MAX_RESIDUAL_OVER_NOISE * noise, STILL_RESIDUAL_UT):
        raise ValueError(
            f"the motor run-up at {tt[0]:.1f}..{tt[-1]:.1f} s: the readings leave the straight line in the throttle by "
            f"{rms:.3g} uT RMS, {rms / noise:.1f} times their noise of {noise:.3g} uT; hold the unit still while "
            "the motor runs up"
        )
    return MotorFit(coef[1], rms, noise)
