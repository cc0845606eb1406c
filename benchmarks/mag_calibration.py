"""Magnetometer calibration end to end: the targets on the rig with the consumer profile.

1. ``bench calibrate scenarios/rig-tumble.toml``: the batch ellipsoid fit against the injected
   hard and soft iron (targets: hard iron within 1 % of the field, soft iron within 1 %
   relative Frobenius, corrected magnitude RMS at most 1 %).
2. The estimator's online iron learner on the same tumble, no calibration loaded (target:
   hard iron within 2 % of the field after 60 s of tumbling), with the soft iron it learnt
   beside it, a diagnostic run with the batch soft iron loaded (hard iron left to learn), and
   the target's spread over other seeds of the tumble.
3. The DCM estimator's heading error without and with the calibration file
   (``dcm:mag_calibration=FILE``) on other flights of the same sensor unit: the rig's gimbal
   programme, and the quadrotor path flown with the rig's hard and soft iron; beside it the
   compass's own (the magnetometer alone, tilt from Truth), which isolates the calibration
   from the estimator's tracking.

Run: .venv/bin/python benchmarks/mag_calibration.py [--cache-dir DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

import estimator
from bench.cache import Cache
from bench.calibrate_cli import load_input
from bench.calibrate_cli import main as bench_main
from bench.estimators import resolve
from bench.magcal import MagCalibration, heading_error_deg, online_hard_iron_uT
from bench.pipeline import get_measurements, get_truth
from bench.scenario import load_scenario
from bench.score import score, soft_iron_error_ratio

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
TUMBLING_S = (20.0, 40.0, 60.0)
OTHER_SEEDS = range(12, 17)


def _online_error_ratios(meas, config, after_s: np.ndarray) -> np.ndarray:
    """|learnt - injected hard iron| / field after each of ``after_s`` (from t = 0)."""
    t_s, h_uT = online_hard_iron_uT(meas, config)
    injected = np.asarray(meas.meta["injected"]["mag_hard_iron_uT"])
    at = np.searchsorted(t_s, after_s, side="right") - 1
    return np.linalg.norm(h_uT[at] - injected, axis=1) / np.linalg.norm(meas.meta["earth_field_ned_uT"])


def _soft_iron_error(meas, config, until_s: float) -> float:
    """The soft iron learnt by ``until_s`` against the injected one (``soft_iron_error_ratio``)."""
    imu, mag = meas.imu_t_s <= until_s, meas.mag_t_s <= until_s
    est = estimator.replay(meas.imu_t_s[imu], meas.gyro_rad_s[imu], meas.accel_m_s2[imu], mag_t_s=meas.mag_t_s[mag],
                           mag_uT=meas.mag_uT[mag], config=config)
    return soft_iron_error_ratio(est.meta["mag_soft_iron"], meas.meta["injected"]["mag_soft_iron"], config)


def _online(meas, rest_s: float, cal: MagCalibration, tumble: Path, cache_dir: Path | None) -> None:
    base = estimator.DcmConfig(mag_declination_rad=meas.meta["mag_declination_rad"])
    runs = {
        "default settings (the target)": base,
        # the learner asked to run over a calibration (by default it is off there)
        "batch soft iron loaded": dataclasses.replace(base.with_mag_calibration(np.zeros(3), cal.soft_iron),
                                                      mag_iron_memory_calibrated_s=base.mag_iron_memory_s),
    }
    print("\nonline hard-iron cancellation on the tumble, |learnt - injected| / field after s of tumbling:")
    print(f"  {'':42}" + "".join(f"{t:>8.0f} s" for t in TUMBLING_S))
    for name, config in runs.items():
        ratios = _online_error_ratios(meas, config, rest_s + np.array(TUMBLING_S))
        print(f"  {name:42}" + "".join(f"{r * 100:8.1f} %" for r in ratios))
    soft = [_soft_iron_error(meas, base, rest_s + t) for t in TUMBLING_S]
    print(f"  {'default settings: its soft iron (rel. Frob.)':42}" + "".join(f"{r * 100:8.1f} %" for r in soft))
    at_60_s = []
    for seed in OTHER_SEEDS:
        other, _ = load_input(tumble, seed=seed, cache_dir=cache_dir)
        at_60_s.append(_online_error_ratios(other, base, np.array([rest_s + TUMBLING_S[-1]]))[0])
    shown = ", ".join(f"{r * 100:.1f}" for r in at_60_s)
    print(f"  default settings, seeds {OTHER_SEEDS.start}-{OTHER_SEEDS.stop - 1} after {TUMBLING_S[-1]:.0f} s: {shown} %")


def _heading(name: str, scenario, cache: Cache, cal_file: Path) -> None:
    truth, key, _ = get_truth(scenario, cache)
    meas = get_measurements(scenario, truth, key, cache)
    cells = []
    for spec in ("dcm", f"dcm:mag_calibration={cal_file}"):
        s = score(truth, meas, resolve(spec)[1](meas))
        cells.append(f"{s['heading_rms_deg']:6.2f} / {s['heading_p95_deg']:6.2f}")
    for cal in (None, MagCalibration.load(cal_file)):
        cells.append(f"{heading_error_deg(truth, meas, cal)['rms_deg']:6.2f}")
    print(f"  {name:42}" + "".join(f"{c:>18}" for c in cells[:2]) + "".join(f"{c:>10}" for c in cells[2:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache-dir", type=Path, default=None, help="the bench's flight cache (default: its own)")
    args = parser.parse_args()
    cache = Cache(args.cache_dir)
    cache_args = ["--cache-dir", str(args.cache_dir)] if args.cache_dir else []
    with tempfile.TemporaryDirectory() as tmp:
        cal_file = Path(tmp) / "mag.json"
        tumble = SCENARIOS / "rig-tumble.toml"
        print(f"$ bench calibrate {tumble.relative_to(SCENARIOS.parent)} -o mag.json")
        if bench_main(["calibrate", str(tumble), "-o", str(cal_file), *cache_args]) != 0:
            raise SystemExit("calibration refused")
        cal = MagCalibration.load(cal_file)
        meas, _ = load_input(tumble, cache_dir=args.cache_dir)
        rig = load_scenario(tumble)[0]
        _online(meas, rig.mujoco.rest_s, cal, tumble, args.cache_dir)

        gimbal = load_scenario(SCENARIOS / "rig-gimbal.toml")[0]
        quad = load_scenario(SCENARIOS / "quadrotor-path.toml")[0]
        quad = quad.model_copy(update={"sensors": dataclasses.replace(quad.sensors, overrides=rig.sensors.overrides)})
        print("\nheading error (deg), the same sensor unit:")
        print(f"  {'':42}{'DCM RMS / p95':>36}{'compass RMS':>20}")
        print(f"  {'':42}" + "".join(f"{c:>18}" for c in ("uncalibrated", "calibrated")) + "".join(f"{c:>10}" for c in ("uncal.", "cal.")))
        _heading(f"rig-gimbal seed {gimbal.meta.seed}", gimbal, cache, cal_file)
        _heading(f"quadrotor-path with the rig's iron, seed {quad.meta.seed}", quad, cache, cal_file)


if __name__ == "__main__":
    main()
