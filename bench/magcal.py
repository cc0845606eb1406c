"""Batch magnetometer calibration: an ellipsoid fit of readings taken in all orientations.

A magnetometer reads ``m = W b + h + noise`` (``sensors.magnetometer``): the body-frame Earth
field ``b`` (constant magnitude B) through the soft-iron matrix W, plus the hard-iron offset
h. The readings therefore lie on an ellipsoid centred on h. The fit:

1. an algebraic ellipsoid fit after Li and Griffiths (2004), "Least squares ellipsoid
   specific fitting" (the constraint 4J - I^2 = 1 makes the quadric an ellipsoid), on the
   readings centred and scaled for conditioning. It gives the centre (the hard iron) and the
   quadric matrix M; ``(m - h)^T M (m - h) = 1`` on the ellipsoid.
2. the soft-iron correction ``R_T = Rr^T Rs Rr``: with M = V diag(l) V^T (V = Rr^T holds the
   ellipsoid's axes, 1/sqrt(l) its radii), ``R_T = B V diag(sqrt(l)) V^T``, the symmetric
   square root of M scaled so the corrected field ``R_T (m - h)`` has the reference
   magnitude B (the WMM field magnitude at the place). For symmetric W this is W^-1.
3. optionally a Levenberg-Marquardt refinement (``scipy.optimize.least_squares``) of h and
   the six elements of symmetric R_T, minimising ``|R_T (m - h)| - B`` (the geometric error
   the algebraic fit only approximates).

Quality figures: the RMS of ``|m_corrected| - B`` (uT and as a fraction of B), the sphere
coverage (fraction of a 20-cell partition of directions holding samples), and the condition
number of the fit's (scaled) design matrix. Data covering too little of the sphere are
refused with a message saying which directions are missing and how to turn the sensor.

Where the readings hold a motor run-up (the unit still, the throttle up and back), the
motor's interference is fitted first (``bench.mag_motor``) and taken off every reading
before the iron is fitted; the calibration holds it, and the driver takes ``throttle *
motor_uT`` off each reading.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import least_squares

from contracts import read_json_document, write_atomically

from .mag_motor import fit_motor, without_interference

if TYPE_CHECKING:
    from estimator import DcmConfig

COVERAGE_CELLS = 20
MIN_CELL_SAMPLES = 3
MIN_COVERAGE = 0.7  # of the 20 cells; a tumble or the gimbal programme covers all of them
MAX_CONDITION = 100.0  # of the scaled design matrix, its fit left out: the rig 5, a sphere 3.3, a circle or a band within 6 deg of one 270-300
MIN_SAMPLES = 50
RADIUS_RANGE = (0.5, 2.0)  # sphere-fit radius over B: soft iron within +-50 %
AXIS_CONE_DEG = 45.0  # "near +x": within this angle of the axis
FORMAT = "mag_calibration"
FORMAT_VERSION = 1


class CalibrationError(ValueError):
    """The data cannot give a trustworthy calibration; the message says what is missing."""


@dataclasses.dataclass(frozen=True)
class MagCalibration:
    """Hard and soft iron, and the motor's interference where a run-up measured it:
    ``m_corrected = soft_iron @ (m - hard_iron_uT - throttle * motor_uT)``, body axes, uT."""

    hard_iron_uT: np.ndarray  # (3,), the ellipsoid's centre
    soft_iron: np.ndarray  # (3, 3), symmetric R_T
    field_uT: float  # the reference magnitude B the correction is scaled to
    rms_uT: float  # RMS of |m_corrected| - B
    coverage: float  # fraction of the COVERAGE_CELLS direction cells holding samples
    condition_number: float  # of the scaled algebraic-fit design matrix, the fit's own null direction left out
    n_samples: int
    refined: bool  # Levenberg-Marquardt refinement ran
    source: str = ""
    motor_uT: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))  # (3,), raw axes, at full throttle
    motor_rms_uT: float = math.nan  # the run-up's readings about their lines (nan: no run-up)

    @property
    def rms_ratio(self) -> float:
        return self.rms_uT / self.field_uT

    def apply(self, mag_uT: np.ndarray, throttle: np.ndarray | None = None) -> np.ndarray:
        """Corrected readings, (N, 3); ``throttle`` (N,) 0..1 at each, where known (None
        leaves the motor's interference in)."""
        return (self.without_motor(mag_uT, throttle) - self.hard_iron_uT) @ self.soft_iron.T

    def without_motor(self, mag_uT: np.ndarray, throttle: np.ndarray | None) -> np.ndarray:
        """Raw readings (N, 3) with the motor's interference at ``throttle`` (N,) taken off:
        the compass driver's part, for an estimator that applies the hard and soft iron
        itself (``configure``). Unchanged where the throttle is unknown (None)."""
        m = np.asarray(mag_uT, dtype=np.float64)
        if throttle is None or not np.any(self.motor_uT):
            return m
        return without_interference(m, throttle, self.motor_uT)

    def throttle_for(self, meas) -> np.ndarray | None:
        """The throttle a driver corrects ``meas``'s readings with (its ``mag_throttle``),
        warning where this calibration holds a motor term and the readings carry none."""
        if meas.mag_throttle is None and np.any(self.motor_uT):
            warnings.warn(f"{self.source or 'the magnetometer calibration'}: the readings carry no throttle "
                          "(mag_throttle), so the motor's interference stays in them", stacklevel=2)
        return meas.mag_throttle

    def to_dict(self) -> dict:
        return {
            "kind": FORMAT,
            "version": FORMAT_VERSION,
            "model": "m_corrected = soft_iron @ (m_raw - hard_iron_uT - throttle * motor_uT_full_throttle), body axes",
            "hard_iron_uT": self.hard_iron_uT.tolist(),
            "soft_iron": self.soft_iron.tolist(),
            "motor_uT_full_throttle": self.motor_uT.tolist(),
            "field_uT": self.field_uT,
            "quality": {
                "rms_uT": self.rms_uT,
                "rms_ratio": self.rms_ratio,
                "coverage": self.coverage,
                "condition_number": self.condition_number,
                "n_samples": self.n_samples,
                "refined": self.refined,
                # strict JSON has no NaN: without a run-up the figure is left out
                **({} if math.isnan(self.motor_rms_uT) else {"motor_rms_uT": self.motor_rms_uT}),
            },
            "source": self.source,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the JSON file the estimator configuration loads (atomically)."""
        return save_document(self.to_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> MagCalibration:
        """Read a file ``save`` wrote; CalibrationError names the file and the field at fault."""
        path = Path(path)
        doc = read_json_document(path, FORMAT, "calibration file", CalibrationError)
        h = field_array(path, doc, "hard_iron_uT", (3,), "3 numbers (uT)")
        W = field_array(path, doc, "soft_iron", (3, 3), "a 3x3 matrix")
        if not np.linalg.det(W) > 0:
            raise CalibrationError(f"{path}: soft_iron: determinant {np.linalg.det(W):.3g}, a correction must have a positive one")
        field = field_array(path, doc, "field_uT", (), "a positive number (uT)")
        if not field > 0:
            raise CalibrationError(f"{path}: field_uT = {doc['field_uT']!r}: must be a positive number (uT)")
        motor = np.zeros(3)  # files from before the motor fit have no motor term
        if "motor_uT_full_throttle" in doc:
            motor = field_array(path, doc, "motor_uT_full_throttle", (3,), "3 numbers (uT)")
        figures = (("rms_uT", float, math.nan), ("coverage", float, math.nan), ("condition_number", float, math.nan),
                   ("n_samples", int, 0), ("refined", bool, False), ("motor_rms_uT", float, math.nan))
        quality = quality_figures(path, doc, figures)
        return cls(hard_iron_uT=h, soft_iron=W, field_uT=float(field), source=str(doc.get("source", "")),
                   motor_uT=motor, **{name: value for (name, _, _), value in zip(figures, quality)})

    def configure(self, config: DcmConfig) -> DcmConfig:
        """``config`` set to apply this calibration to every reading before anything else."""
        return config.with_mag_calibration(self.hard_iron_uT, self.soft_iron)


def save_document(doc: dict, path: str | os.PathLike) -> Path:
    """A calibration file: the document as indented JSON, written atomically."""
    text = (json.dumps(doc, indent=2) + "\n").encode()
    return write_atomically(path, lambda fh: fh.write(text))


def quality_figures(path: Path, doc: dict, figures: tuple[tuple[str, type, object], ...]) -> tuple:
    """A calibration file's quality figures, (name, type, default where absent) each: they are
    for reading only, so a file without them still loads; CalibrationError naming the file
    when one is not of its type."""
    q = doc.get("quality", {}) if isinstance(doc.get("quality"), dict) else {}
    try:
        return tuple(kind(q.get(name, default)) for name, kind, default in figures)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{path}: quality: {exc}") from None


def field_array(path: Path, doc: dict, key: str, shape: tuple, what: str) -> np.ndarray:
    """A calibration file's numeric field of this shape; CalibrationError naming the file,
    the field and its value otherwise."""
    if key not in doc:
        raise CalibrationError(f"{path}: {key} is missing ({what})")
    try:
        value = np.asarray(doc[key], dtype=np.float64)
    except (TypeError, ValueError):
        value = None
    if value is None or value.shape != shape or not np.all(np.isfinite(value)):
        raise CalibrationError(f"{path}: {key} = {doc[key]!r}: must be {what}")
    return value


# --- directions ------------------------------------------------------------------------


def cell_centres(n: int = COVERAGE_CELLS) -> np.ndarray:
    """n nearly equal-area cells of the sphere: the nearest of n Fibonacci-lattice points."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def direction_coverage(directions: np.ndarray, n_cells: int = COVERAGE_CELLS, min_count: int = MIN_CELL_SAMPLES) -> float:
    """Fraction of the n_cells direction cells holding at least min_count of the unit vectors."""
    u = np.asarray(directions, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    cells = np.argmax(u @ cell_centres(n_cells).T, axis=1)
    counts = np.bincount(cells, minlength=n_cells)
    return float(np.mean(counts >= min_count))


def missing_axes(directions: np.ndarray, cone_deg: float = AXIS_CONE_DEG, min_count: int = MIN_CELL_SAMPLES) -> list[str]:
    """The signed body axes ('+x', '-y', ...) with fewer than min_count directions near them."""
    u = np.asarray(directions, dtype=np.float64)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    c = math.cos(math.radians(cone_deg))
    out = []
    for k, axis in enumerate("xyz"):
        for sign, label in ((1.0, "+"), (-1.0, "-")):
            if np.count_nonzero(sign * u[:, k] > c) < min_count:
                out.append(label + axis)
    return out


def _advice(u: np.ndarray, missing: list[str]) -> str:
    """How to turn the sensor so the field reaches the missing directions."""
    if not missing:
        return "spread the orientations more evenly"
    axes = sorted({m[1] for m in missing})
    mean = u.mean(axis=0)
    if np.linalg.norm(mean) > 0.5 and len(axes) == 3:
        # the field kept to a cone about one body axis: the sensor turned about that axis only
        k = "xyz"[int(np.argmax(np.abs(mean)))]
        others = [a for a in "xyz" if a != k]
        return f"the samples turn about the {k} axis only; rotate about the {others[0]} and {others[1]} axes too"
    if len(axes) == 1:
        others = [a for a in "xyz" if a != axes[0]]
        return f"rotate about the {others[0]} or {others[1]} axis too"
    if len(axes) == 2:
        (k,) = [a for a in "xyz" if a not in axes]
        return f"rotate about the {k} axis too"
    return "turn the sensor through all orientations (about all three axes)"


# --- fits ------------------------------------------------------------------------------


def fit_sphere(m: np.ndarray) -> tuple[np.ndarray, float]:
    """Linear least-squares sphere: |m|^2 = 2 m.c + k; returns centre and radius."""
    A = np.column_stack([2 * m, np.ones(len(m))])
    sol, *_ = np.linalg.lstsq(A, np.sum(m * m, axis=1), rcond=None)
    c = sol[:3]
    return c, float(math.sqrt(max(sol[3] + c @ c, 0.0)))


def fit_ellipsoid(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Li and Griffiths' ellipsoid-specific algebraic fit.

    Returns the centre c (3,), the shape matrix M (3, 3) with (m - c)^T M (m - c) = 1 on the
    ellipsoid, and the condition number of the (scaled) design matrix without its smallest
    singular value: that one is the fitted quadric's own residual (zero for readings without
    noise), while a second small one means a second quadric fits as well (readings near a
    plane or a line). Raises CalibrationError when the best quadric is not an ellipsoid.
    """
    mu = m.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((m - mu) ** 2, axis=1))))
    x, y, z = ((m - mu) / s).T
    D = np.array([x * x, y * y, z * z, 2 * y * z, 2 * x * z, 2 * x * y, 2 * x, 2 * y, 2 * z, np.ones_like(x)])
    singular = np.linalg.svd(D.T, compute_uv=False)
    cond = float(singular[0] / singular[-2]) if singular[-2] > 0 else math.inf
    S = D @ D.T
    S11, S12, S22 = S[:6, :6], S[:6, 6:], S[6:, 6:]
    k = 4.0
    C = np.zeros((6, 6))
    C[:3, :3] = k / 2 - 1
    np.fill_diagonal(C[:3, :3], -1.0)
    C[3:, 3:] = -k * np.eye(3)
    S22_S12T = np.linalg.solve(S22, S12.T)
    E = np.linalg.solve(C, S11 - S12 @ S22_S12T)
    vals, vecs = np.linalg.eig(E)
    v1 = np.real(vecs[:, int(np.argmax(np.real(vals)))])
    v2 = -S22_S12T @ v1
    a, b, c, f, g, h = v1
    p, q, r, d = v2
    Q = np.array([[a, h, g], [h, b, f], [g, f, c]])
    centre = -np.linalg.solve(Q, np.array([p, q, r]))
    scale = centre @ Q @ centre - d
    Mn = Q / scale
    if not np.all(np.linalg.eigvalsh(Mn) > 0):
        raise CalibrationError("the readings do not lie on an ellipsoid (the best quadric is not one)")
    return mu + s * centre, Mn / (s * s), cond


def _sqrtm_spd(M: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(M)
    return (V * np.sqrt(lam)) @ V.T


def _refine(m: np.ndarray, h: np.ndarray, A: np.ndarray, field_uT: float) -> tuple[np.ndarray, np.ndarray]:
    iu = np.triu_indices(3)

    def unpack(x):
        S = np.zeros((3, 3))
        S[iu] = x[3:]
        return x[:3], S + np.triu(S, 1).T

    def residual(x):
        hh, AA = unpack(x)
        return np.linalg.norm((m - hh) @ AA.T, axis=1) - field_uT

    sol = least_squares(residual, np.concatenate([h, A[iu]]), method="lm", x_scale="jac")
    return unpack(sol.x)


def calibrate(
    mag_uT: np.ndarray,
    field_uT: float,
    *,
    refine: bool = True,
    min_coverage: float = MIN_COVERAGE,
    max_condition: float = MAX_CONDITION,
    source: str = "",
) -> MagCalibration:
    """Fit hard and soft iron to readings (N, 3) uT of a field of magnitude ``field_uT``.

    Raises CalibrationError, saying what is missing, for too few samples, too little of the
    sphere covered, an ill-conditioned fit or readings that do not form an ellipsoid.
    """
    m = np.asarray(mag_uT, dtype=np.float64)
    if m.ndim != 2 or m.shape[1] != 3:
        raise CalibrationError(f"magnetometer readings must be (N, 3), got {m.shape}")
    m = m[np.all(np.isfinite(m), axis=1)]
    if len(m) < MIN_SAMPLES:
        raise CalibrationError(f"{len(m)} magnetometer samples: a calibration needs at least {MIN_SAMPLES}")
    if not field_uT > 0:
        raise CalibrationError(f"field_uT = {field_uT}: the reference magnitude must be positive")
    # coverage first, about a sphere fit's centre: robust where an ellipsoid fit is not
    c0, radius = fit_sphere(m)
    plausible = RADIUS_RANGE[0] * field_uT < radius < RADIUS_RANGE[1] * field_uT
    # an implausible sphere (a short arc, a circle, a cluster): judge directions about the mean
    u0 = m - (c0 if plausible else m.mean(axis=0))
    u0 = u0 / np.maximum(np.linalg.norm(u0, axis=1, keepdims=True), 1e-300)
    cov0, gaps = direction_coverage(u0), missing_axes(u0)
    where = f"; no samples near {', '.join(gaps)}" if gaps else ""
    if not plausible:
        advice = _advice(u0, gaps) if gaps else "turn the sensor through all orientations"
        raise CalibrationError(
            f"the readings span too small a part of the field's sphere (a sphere through them has radius "
            f"{radius:.3g} uT, the field is {field_uT:.3g} uT){where}: {advice}"
        )
    if cov0 < min_coverage or gaps:
        raise CalibrationError(
            f"the readings cover {cov0 * 100:.0f} % of directions (a calibration needs {min_coverage * 100:.0f} %, "
            f"and samples near every axis){where}: {_advice(u0, gaps)}"
        )
    h, M, cond = fit_ellipsoid(m)
    if cond > max_condition:
        raise CalibrationError(
            f"the ellipsoid fit is ill-conditioned (condition number {cond:.3g} > {max_condition:.3g}): "
            "the readings are too close to a plane or a line; turn the sensor through more orientations"
        )
    A = field_uT * _sqrtm_spd(M)
    if refine:
        h, A = _refine(m, h, A, field_uT)
    corrected = (m - h) @ A.T
    resid = np.linalg.norm(corrected, axis=1) - field_uT
    return MagCalibration(
        hard_iron_uT=h,
        soft_iron=A,
        field_uT=float(field_uT),
        rms_uT=float(np.sqrt(np.mean(resid**2))),
        coverage=direction_coverage(corrected),
        condition_number=cond,
        n_samples=len(m),
        refined=refine,
        source=source,
    )


def reference_field_uT(meas) -> float:
    """The WMM field magnitude of a Measurements' place and date (its meta, else the WMM)."""
    meta = meas.meta
    if "earth_field_ned_uT" in meta:
        return float(np.linalg.norm(meta["earth_field_ned_uT"]))
    from sensors.magnetometer import earth_field_ned_uT

    try:
        origin = (meta["origin_lat_deg"], meta["origin_lon_deg"], meta["origin_alt_m"])
    except KeyError:
        raise CalibrationError("the recording names no place (origin_lat_deg/lon/alt): give the field magnitude") from None
    date = dt.date.fromisoformat(meta["date"]) if "date" in meta else dt.date.today()
    return float(np.linalg.norm(earth_field_ned_uT(*origin, date)))


def calibrate_measurements(meas, field_uT: float | None = None, **kwargs) -> MagCalibration:
    """Calibrate from a Measurements' magnetometer stream (reference field from its meta);
    where it holds a motor run-up (``bench.mag_motor``), the motor's interference first, and
    the iron from readings with it taken off."""
    B = reference_field_uT(meas) if field_uT is None else float(field_uT)
    kwargs.setdefault("source", str(meas.meta.get("source", "")))
    if meas.mag_throttle is None:
        return calibrate(meas.mag_uT, B, **kwargs)
    try:
        motor = fit_motor(meas.mag_t_s, meas.mag_uT, meas.mag_throttle)
    except ValueError as exc:
        raise CalibrationError(str(exc)) from None
    if motor is None:
        return calibrate(meas.mag_uT, B, **kwargs)
    iron = calibrate(without_interference(meas.mag_uT, meas.mag_throttle, motor.interference_uT), B, **kwargs)
    return dataclasses.replace(iron, motor_uT=motor.interference_uT, motor_rms_uT=motor.rms_uT)


def compare_with_injected(cal: MagCalibration, meas) -> dict[str, float]:
    """Errors of a calibration against the values the sensor layer injected (the bench knows them).

    The ideal correction of ``m = W b + h`` is W^-1 (symmetric, like R_T). Returns the hard-iron
    error (uT, and over B), the soft-iron relative Frobenius error ||R_T - W^-1|| / ||W^-1||, and
    the RMS of the corrected magnitude's error over B.
    """
    inj = meas.meta["injected"]
    h = np.asarray(inj["mag_hard_iron_uT"])
    W_inv = np.linalg.inv(np.asarray(inj["mag_soft_iron"]))
    err_h = float(np.linalg.norm(cal.hard_iron_uT - h))
    return {
        "hard_iron_error_uT": err_h,
        "hard_iron_error_ratio": err_h / cal.field_uT,
        "soft_iron_error_ratio": float(np.linalg.norm(cal.soft_iron - W_inv) / np.linalg.norm(W_inv)),
        "magnitude_rms_ratio": cal.rms_ratio,
    }


def heading_error_deg(truth, meas, cal: MagCalibration | None = None) -> dict[str, float]:
    """Heading error of the magnetometer alone (raw, or corrected by ``cal``), tilt from Truth.

    Each reading is rotated to NED with the true attitude; its horizontal direction against
    the reference field's (WMM at the origin) is the heading error a compass would make.
    Returns RMS and max in degrees.
    """
    idx = np.clip(np.searchsorted(truth.t_s, meas.mag_t_s - 1e-9), 0, len(truth) - 1)
    m = meas.mag_uT if cal is None else cal.apply(meas.mag_uT)
    m_ned = np.einsum("nij,nj->ni", truth.R_body_to_ned[idx], m)
    B = np.asarray(meas.meta["earth_field_ned_uT"])
    err = np.angle(np.exp(1j * (np.arctan2(m_ned[:, 1], m_ned[:, 0]) - math.atan2(B[1], B[0]))))
    return {"rms_deg": float(np.degrees(np.sqrt(np.mean(err**2)))), "max_deg": float(np.degrees(np.max(np.abs(err))))}


def online_hard_iron_uT(meas, config: DcmConfig) -> tuple[np.ndarray, np.ndarray]:
    """The hard iron the estimator's online offset learner holds after each magnetometer
    reading, streaming ``meas`` (IMU, magnetometer, GPS, barometer, merged by time as
    ``estimator.replay`` merges them) through ``estimator.DcmEstimator``.

    Returned in the sensor's own axes (``DcmConfig.sensor_axes_hard_iron_uT``), so it compares
    with the injected hard iron whatever calibration is loaded. Returns (mag_t_s (N,), hard
    iron (N, 3) uT).
    """
    import estimator

    est = estimator.DcmEstimator(config)
    # at equal times the IMU goes first, then magnetometer, GPS and barometer, as in replay
    streams = (meas.imu_t_s, meas.mag_t_s, meas.gps_available_t_s, meas.baro_t_s)
    t = np.concatenate(streams)
    kind = np.concatenate([np.full(len(s), k) for k, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s)) for s in streams])
    order = np.lexsort((kind, t))
    offsets = np.empty((len(meas.mag_t_s), 3))
    for k, i in zip(kind[order], index[order]):
        if k == 0:
            est.update_imu(meas.imu_t_s[i], meas.gyro_rad_s[i], meas.accel_m_s2[i])
        elif k == 1:
            est.update_mag(meas.mag_t_s[i], meas.mag_uT[i])
            offsets[i] = est.mag_offset_uT
        elif k == 2:
            est.update_gps(meas.gps_available_t_s[i], meas.gps_pos_ned_m[i], meas.gps_vel_ned_m_s[i])
        else:
            est.update_baro(meas.baro_t_s[i], meas.baro_pressure_pa[i])
    return meas.mag_t_s.copy(), config.sensor_axes_hard_iron_uT(offsets)
