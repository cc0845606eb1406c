"""GPS and barometer aiding on the shipped scenarios: the figures the aiding is judged by.

1. Inclination RMS in the sustained 45 deg bank turn (``bank-45-sustained``, 1.41 g along
   body z for two turns) for the DCM with GPS aiding, the DCM without it and VQF, all on the
   same Measurements, over several seeds; then the same with the tactical IMU profile, and
   with its compass calibrated (the injected hard and soft iron given to the estimator) and
   then its accelerometer too (turn-on offset, scale and misalignment removed), to separate
   what the consumer parts cost from what the estimator does.
2. The accelerometer offset the DCM ended with against the injected one.
3. Horizontal position RMS against the GPS fixes' own error (from the first fix on).
4. Horizontal position error at the end of the 30 s outage of ``gps-outage-turn``, also with
   the compass calibrated.

Run: .venv/bin/python benchmarks/gps_aiding.py [--seeds 5 6 7 8] [--cache-dir build/cache]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from bench.cache import Cache
from bench.estimators import _dcm, resolve
from bench.magcal import MagCalibration
from bench.pipeline import get_measurements, get_truth, with_seed
from bench.scenario import load_scenario
from bench.score import _tail_mean, errors_of, score
from contracts import Measurements, Truth

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def _flight(name: str, seed: int, cache: Cache, profile: str | None = None) -> tuple[Truth, Measurements]:
    scenario = with_seed(load_scenario(SCENARIOS / f"{name}.toml")[0], seed)
    if profile is not None:
        scenario = scenario.model_copy(update={"sensors": dataclasses.replace(scenario.sensors, profile=profile)})
    truth, key, _ = get_truth(scenario, cache)
    return truth, get_measurements(scenario, truth, key, cache)


def _rms_deg(x: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(x**2))))


def _injected_calibration(meas: Measurements) -> MagCalibration:
    """The compass calibration a perfect ``bench calibrate`` of this very unit would give."""
    inj = meas.meta["injected"]
    field = float(np.linalg.norm(meas.meta["earth_field_ned_uT"]))
    return MagCalibration(np.asarray(inj["mag_hard_iron_uT"]), np.linalg.inv(np.asarray(inj["mag_soft_iron"])), field,
                          0.0, 1.0, 1.0, 0, False, "injected")


def _accel_calibrated(meas: Measurements) -> Measurements:
    """The readings a perfect six-position calibration of this unit would leave: its turn-on
    offset, scale and misalignment removed; its drift (temperature, bias instability, random
    walk) kept."""
    inj = meas.meta["injected"]
    gain = np.asarray(inj["accel_gain_matrix"])
    fixed = np.linalg.solve(gain, (meas.accel_m_s2 - np.asarray(inj["accel_turn_on_bias_m_s2"])).T).T
    return dataclasses.replace(meas, accel_m_s2=fixed)


def inclination_table(seeds: list[int], cache: Cache) -> None:
    print("bank-45-sustained, inclination RMS (deg): dcm (GPS aided) / dcm-no-gps / vqf;"
          " the DCM with the compass, then also the accelerometer, calibrated (aided / no GPS)")
    for profile in (None, "tactical"):
        for seed in seeds:
            truth, meas = _flight("bank-45-sustained", seed, cache, profile)
            row = [_rms_deg(errors_of(truth, resolve(spec)[1](meas)).inclination_rad) for spec in ("dcm", "dcm-no-gps", "vqf")]
            cal = _injected_calibration(meas)
            both = _accel_calibrated(meas)
            calibrated = [_rms_deg(errors_of(truth, _dcm(m, use_gps=gps, mag_calibration=cal)).inclination_rad)
                          for m in (meas, both) for gps in (True, False)]
            label = f"{profile or 'consumer'} seed {seed}"
            print(f"  {label:18s} {row[0]:6.2f} / {row[1]:6.2f} / {row[2]:6.2f}    compass: "
                  f"{calibrated[0]:5.2f} / {calibrated[1]:5.2f}    and accelerometer: {calibrated[2]:5.2f} / {calibrated[3]:5.2f}")


def offsets_and_position(seeds: list[int], cache: Cache) -> None:
    print("\nbank-45-sustained, consumer: accelerometer offset (m/s^2) and horizontal position")
    for seed in seeds:
        truth, meas = _flight("bank-45-sustained", seed, cache)
        est = resolve("dcm")[1](meas)
        scores = score(truth, meas, est)  # offset and position errors as every run scores them
        learnt, injected = _tail_mean(est.accel_offset_m_s2), _tail_mean(meas.injected_accel_bias_m_s2)
        ratio, est_rms = scores["accel_offset_error_end_ratio"], scores["pos_horizontal_rms_m"]
        gps_pos = truth.at("pos_ned_m", meas.gps_t_s)
        gps_rms = np.sqrt(np.mean(np.sum((meas.gps_pos_ned_m[:, :2] - gps_pos[:, :2]) ** 2, axis=1)))
        print(f"  seed {seed}: offset learnt {np.round(learnt, 3)}, injected {np.round(injected, 3)}, error "
              f"{100 * ratio:.0f} % of it; position RMS {est_rms:.2f} m against the fixes' {gps_rms:.2f} m "
              f"({est_rms / gps_rms:.2f}x)")


def outage(seeds: list[int], cache: Cache) -> None:
    print("\ngps-outage-turn: horizontal position error through the 30 s outage (m)")
    start_s, end_s = load_scenario(SCENARIOS / "gps-outage-turn.toml")[0].sensors.gps_outages[0]
    for seed in seeds:
        truth, meas = _flight("gps-outage-turn", seed, cache)
        pos = truth.at("pos_ned_m", meas.imu_t_s)
        i0, i1 = np.searchsorted(meas.imu_t_s, [start_s, end_s])
        drift = []
        for est in (resolve("dcm")[1](meas), _dcm(meas, mag_calibration=_injected_calibration(meas))):
            err = np.linalg.norm(est.pos_ned_m[:, :2] - pos[:, :2], axis=1)
            drift.append((err[i0], err[i1 - 1]))
        print(f"  seed {seed}: {drift[0][0]:.1f} at the start, {drift[0][1]:.1f} at the end"
              f"    compass calibrated: {drift[1][0]:.1f}, {drift[1][1]:.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[5, 6, 7, 8])
    parser.add_argument("--cache-dir", type=Path, default=Path("build/cache"))
    args = parser.parse_args()
    cache = Cache(args.cache_dir)
    inclination_table(args.seeds, cache)
    offsets_and_position(args.seeds, cache)
    outage([16, 11, 12, 13], cache)


if __name__ == "__main__":
    main()
