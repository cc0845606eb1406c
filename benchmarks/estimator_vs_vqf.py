"""Speed of the batch path: estimator.replay against the vqf package's offline filter.

Both run on the same data in the same process: the three BROAD trials (real 9-axis data at
286 Hz) tiled to about two million samples, or, where BROAD is absent, synthetic motion of
the same length. Attitude only for both: the DCM with gyro, accelerometer and magnetometer
(and once more with GPS and barometer aiding, which adds velocity and position),
VQF with its 9-axis batch filter (``offlineVQF``, which also runs its backward pass, and the
single forward ``VQF.updateBatch``). Prints IMU samples per second for each and the ratios.

Run: .venv/bin/python benchmarks/estimator_vs_vqf.py [--samples 2000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import estimator
from timing import best_of

BROAD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "broad"


def _data(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, str]:
    files = sorted(BROAD.glob("*.mat"))
    if files:
        import scipy.io as spio

        trials = [spio.loadmat(f) for f in files]
        gyr = np.concatenate([t["imu_gyr"] for t in trials])
        acc = np.concatenate([t["imu_acc"] for t in trials])
        mag = np.concatenate([t["imu_mag"] for t in trials])
        rate = float(np.squeeze(trials[0]["sampling_rate"]))
        reps = -(-n // len(gyr))
        tile = lambda a: np.ascontiguousarray(np.tile(a, (reps, 1))[:n])  # noqa: E731
        return tile(gyr), tile(acc), tile(mag), rate, f"BROAD trials tiled ({len(files)} files)"
    rng = np.random.default_rng(0)
    rate = 286.0
    t = np.arange(n) / rate
    gyr = np.column_stack([np.sin(0.7 * t), np.cos(0.3 * t), 0.5 * np.sin(0.11 * t)]) + 0.01 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, -9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    mag = np.tile([20.0, 0.0, 45.0], (n, 1)) + 0.3 * rng.standard_normal((n, 3))
    return gyr, acc, mag, rate, "synthetic motion"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2_000_000)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each; the fastest counts")
    args = parser.parse_args()

    from vqf import VQF, offlineVQF

    gyr, acc, mag, rate, source = _data(args.samples)
    n = len(gyr)
    t_s = np.arange(n) / rate
    dt = 1.0 / rate
    print(f"{n} samples at {rate:.0f} Hz, {source}; best of {args.repeat}")

    def dcm(precision: str):
        return lambda: estimator.replay(t_s, gyr, acc, mag_t_s=t_s, mag_uT=mag, precision=precision)

    # Full aiding: GPS at 5 Hz (position and velocity, as from a slow straight flight) and a
    # barometer at 50 Hz beside the 9-axis streams, as the bench passes them.
    gps_t = t_s[:: max(1, int(round(rate / 5.0)))]
    gps_vel = np.tile([20.0, 0.0, 0.0], (len(gps_t), 1))
    gps_pos = np.column_stack([20.0 * gps_t, np.zeros(len(gps_t)), np.zeros(len(gps_t))])
    baro_t = t_s[:: max(1, int(round(rate / 50.0)))]
    baro_p = np.full(len(baro_t), 101325.0)

    def dcm_aided(precision: str):
        return lambda: estimator.replay(t_s, gyr, acc, mag_t_s=t_s, mag_uT=mag, gps_t_s=gps_t, gps_pos_ned_m=gps_pos,
                                        gps_vel_ned_m_s=gps_vel, baro_t_s=baro_t, baro_pressure_pa=baro_p,
                                        precision=precision)

    def dcm_6d():
        return estimator.replay(t_s, gyr, acc)

    def vqf_forward():
        return VQF(dt).updateBatch(gyr, acc, mag)

    def vqf_offline():
        return offlineVQF(gyr, acc, mag, dt)

    timings = {
        "estimator.replay, 9-axis, double": best_of(dcm("double"), args.repeat),
        "estimator.replay, 9-axis, single": best_of(dcm("single"), args.repeat),
        "estimator.replay, 6-axis, double": best_of(dcm_6d, args.repeat),
        "estimator.replay, GPS+baro, double": best_of(dcm_aided("double"), args.repeat),
        "estimator.replay, GPS+baro, single": best_of(dcm_aided("single"), args.repeat),
        "vqf VQF.updateBatch, 9-axis": best_of(vqf_forward, args.repeat),
        "vqf offlineVQF, 9-axis": best_of(vqf_offline, args.repeat),
    }
    for name, seconds in timings.items():
        print(f"  {name:36s} {n / seconds / 1e6:7.2f} M samples/s  ({seconds * 1e3:7.1f} ms)")
    ours = timings["estimator.replay, 9-axis, double"]
    for ref in ("vqf VQF.updateBatch, 9-axis", "vqf offlineVQF, 9-axis"):
        print(f"ratio estimator.replay (9-axis, double) / {ref}: {timings[ref] / ours:.1f}x")


if __name__ == "__main__":
    main()
