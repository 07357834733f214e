"""Where a run's horizontal error comes from: the filter's internal estimates against the
simulator's truth over time (diagnosis only: the truth is read here, never fed to the filter).

Per seed and scenario, every ``--every`` seconds of filter time: along-track and cross-track
position error of the filter's (delayed) state, heading error, odometer scale estimate and
its sigma against the drawn tyre radius, the accelerometer and gyro bias errors against the
simulator's biases, and the along-track velocity error.

Run: ``.venv/bin/python tests/benchmarks/moving_start_diag.py --seed 1
[--scenario moving-start] [--every 5] [--summary]``.
"""

from __future__ import annotations

import argparse
import logging
import math
from dataclasses import replace

import numpy as np

from fusion.ekf import A0, BA0, BG0, P0, SC, V0
from fusion.pipeline import Pipeline, PipelineConfig
from fusion.sim import SensorErrors, datasheet, simulate


def trace(scenario: str, seed: int, every: float, mode: str = "extended",
          config_edit=None, errors=None) -> dict[str, np.ndarray]:
    """``errors``: the simulator's error models (default: the realistic ones); the filter is
    told the default datasheet whatever they are, so one source can be switched off (each has
    its own seed stream: the others' draws stay) to see its share."""
    sim = simulate(scenario, seed, errors)
    ds = sim.dataset
    ds = replace(ds, meta=replace(ds.meta, sensors=datasheet(SensorErrors())))
    cfg = PipelineConfig.from_meta(ds.meta, mode)
    if config_edit is not None:
        cfg = config_edit(cfg)
    pipe = Pipeline(cfg)
    truth = ds.truth
    assert truth is not None
    drawn = sim.drawn
    nominal = ds.meta.vehicle.wheel_radius_m
    true_scale = 0.5 * (drawn.wheel_radius_left_m + drawn.wheel_radius_right_m) / nominal - 1.0
    imu, yg, wh = ds.imu, ds.yaw_gyro, ds.wheels
    events = sorted([(t, 0, i) for i, t in enumerate(yg[:, 0])]
                    + [(t, 1, i) for i, t in enumerate(wh[:, 0])])
    a = 0
    rows = []
    next_t = -math.inf
    for i in range(len(imu)):
        t = imu[i, 0]
        while a < len(events) and events[a][0] <= t:
            _, kind, j = events[a]
            if kind:
                pipe.wheels(wh[j, 0], wh[j, 1], wh[j, 2], True)
            else:
                pipe.yaw_gyro(yg[j, 0], yg[j, 1], True)
            a += 1
        pipe.imu(*imu[i, :7])
        f = pipe.filter
        if f is None or f.tj < next_t:
            continue
        next_t = f.tj + every if next_t == -math.inf else next_t + every
        k = int(np.searchsorted(truth[:, 0], f.tj))
        if k >= len(truth) or abs(truth[k, 0] - f.tj) > 1e-3:
            continue
        tr = truth[k]
        nav = f.nav
        n, e, _ = pipe.frame.ned(nav.lat, nav.lon, nav.h)
        roll, pitch, yaw = nav.euler()
        v = math.hypot(tr[4], tr[5])
        ux, uy = (tr[4] / v, tr[5] / v) if v > 0.5 else (math.cos(math.radians(tr[9])),
                                                           math.sin(math.radians(tr[9])))
        dn, de = n - tr[1], e - tr[2]
        P = f.ekf.P
        kb = int(np.searchsorted(sim.imu_bias[:, 0], f.tj))
        tb = sim.imu_bias[min(kb, len(sim.imu_bias) - 1)]
        rows.append([
            f.tj - truth[0, 0], v, dn * ux + de * uy, -dn * uy + de * ux,
            math.sqrt(P[P0, P0] + P[P0 + 1, P0 + 1]),
            (nav.vn - tr[4]) * ux + (nav.ve - tr[5]) * uy,
            math.degrees(math.remainder(yaw - math.radians(tr[9]), 2 * math.pi)),
            math.degrees(math.sqrt(P[A0 + 2, A0 + 2])),
            math.degrees(roll) - tr[7], math.degrees(pitch) - tr[8],
            f.scale - true_scale, math.sqrt(P[SC, SC]),
            *(f.ba[c] - tb[1 + c] for c in range(3)),
            math.sqrt(P[BA0, BA0]),
            *(math.degrees(f.bg[c] - tb[4 + c]) * 3600 for c in range(3)),
            math.degrees(math.sqrt(P[BG0 + 2, BG0 + 2])) * 3600,
            math.sqrt(P[V0, V0]),
            f.scale, true_scale,
        ])
    cols = ("t", "v", "along", "cross", "sig_h", "dv_al", "dpsi_deg", "sig_psi", "droll",
            "dpitch", "dscale", "sig_sc", "dbax", "dbay", "dbaz", "sig_ba", "dbgx_dh",
            "dbgy_dh", "dbgz_dh", "sig_bgz", "sig_v", "scale", "true_scale")
    arr = np.array(rows)
    return {c: arr[:, i] for i, c in enumerate(cols)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--scenario", default="moving-start")
    parser.add_argument("--every", type=float, default=5.0)
    parser.add_argument("--mode", default="extended")
    parser.add_argument("--without", default="", metavar="LIST",
                        help="simulator error sources off, comma-separated: vibration, "
                             "kvh-bias, tyre, accel-bias, gyro-bias")
    args = parser.parse_args()
    logging.getLogger("fusion").setLevel(logging.ERROR)
    errors = SensorErrors()
    off = {"kvh-bias": {"yaw_gyro_bias_deg_h": 0.0}, "tyre": {"wheel_radius_rel_std": 0.0},
           "accel-bias": {"accel_bias_mps2": 0.0}, "gyro-bias": {"gyro_bias_deg_h": 0.0}}
    for name in filter(None, args.without.split(",")):
        errors = (errors.without_vibration() if name == "vibration"
                  else replace(errors, **off[name]))  # type: ignore[arg-type]
    tr = trace(args.scenario, args.seed, args.every, args.mode, errors=errors)
    shown = ("t", "v", "along", "cross", "sig_h", "dv_al", "dpsi_deg", "sig_psi", "droll",
             "dpitch", "dscale", "sig_sc", "dbax", "dbay", "sig_ba", "dbgz_dh", "sig_bgz")
    print(f"{args.scenario} seed {args.seed}: true scale {tr['true_scale'][0]:+.5f}")
    print("".join(f"{c:>9}" for c in shown))
    for i in range(len(tr["t"])):
        print("".join(f"{tr[c][i]:>9.4f}" if abs(tr[c][i]) < 100 else f"{tr[c][i]:>9.1f}"
                      for c in shown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
