"""Where a run's horizontal error comes from: the filter's internal estimates against the
simulator's truth over time (diagnosis only: the truth is read here, never fed to the filter).

Per seed and scenario, every ``--every`` seconds of filter time: along-track and cross-track
position error of the filter's (delayed) state, heading error, odometer scale estimate and
its sigma against the drawn tyre radius, the accelerometer and gyro bias errors against the
simulator's biases, and the along-track velocity error.

``--without`` switches simulator error sources off. ``--pin`` tells the filter, the moment it
starts, the simulator's values of some states (scale, bias, tilt) and makes them certain: what
a start that knew them would reach (a peeking filter, to find what a start lacks, never a
result). ``--summary`` prints one line per seed, its mean horizontal error over the rows.

Run: ``.venv/bin/python tests/benchmarks/moving_start_diag.py --seed 1
[--scenario moving-start] [--every 5] [--without LIST] [--pin LIST] [--summary --seeds 10]``.
"""

from __future__ import annotations

import argparse
import logging
import math
from dataclasses import replace

import numpy as np

from fusion.ekf import A0, BA0, BG0, BK, P0, SC, V0
from fusion.navfilter import NavFilter
from fusion.pipeline import Pipeline, PipelineConfig
from fusion.rotation import euler_quat
from fusion.sim import SensorErrors, datasheet, simulate

PINNABLE = ("scale", "bias", "tilt")


def _pin(f: NavFilter, what: frozenset[str], sim, true_scale: float, tr: np.ndarray) -> None:
    """The simulator's values of ``what`` into the filter, their covariance rows made nil."""
    P = f.ekf.P

    def certain(i: int) -> None:
        P[i, :] = 0.0
        P[:, i] = 0.0
        P[i, i] = 1e-14

    if "scale" in what:
        f.scale = true_scale
        certain(SC)
    if "bias" in what:
        kb = min(int(np.searchsorted(sim.imu_bias[:, 0], f.tj)), len(sim.imu_bias) - 1)
        f.ba = [float(b) for b in sim.imu_bias[kb, 1:4]]
        f.bg = [float(b) for b in sim.imu_bias[kb, 4:7]]
        f.kvh.bias_rad_s = float(sim.drawn.yaw_gyro_bias_rad_s)
        for i in (*range(BG0, BG0 + 3), *range(BA0, BA0 + 3), BK):
            certain(i)
    if "tilt" in what:
        nav = f.nav
        _, _, yaw = nav.euler()
        nav.qw, nav.qx, nav.qy, nav.qz = euler_quat(math.radians(tr[7]), math.radians(tr[8]),
                                                    yaw)
        certain(A0)
        certain(A0 + 1)


def trace(scenario: str, seed: int, every: float, mode: str = "extended",
          config_edit=None, errors=None, pin: frozenset[str] = frozenset()
          ) -> dict[str, np.ndarray]:
    """``errors``: the simulator's error models (default: the realistic ones); the filter is
    told the default datasheet whatever they are, so one source can be switched off (each has
    its own seed stream: the others' draws stay) to see its share. ``pin``: states told the
    simulator's values at the filter's first step (:data:`PINNABLE`)."""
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
    pinned = not pin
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
        if f is not None and not pinned:
            k = min(int(np.searchsorted(truth[:, 0], f.tj)), len(truth) - 1)
            _pin(f, pin, sim, true_scale, truth[k])
            pinned = True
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
    parser.add_argument("--pin", default="", metavar="LIST",
                        help="states given the simulator's values at the start and made "
                             f"certain, comma-separated: {', '.join(PINNABLE)}")
    parser.add_argument("--summary", action="store_true",
                        help="one line per seed: the mean horizontal error over the rows")
    parser.add_argument("--seeds", type=int, default=0,
                        help="with --summary: seeds 0..N-1 (default: --seed only)")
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
    pin = frozenset(filter(None, args.pin.split(",")))
    if pin - set(PINNABLE):
        parser.error(f"--pin: unknown {', '.join(sorted(pin - set(PINNABLE)))}; "
                     f"choose from {', '.join(PINNABLE)}")
    if args.summary:
        seeds = range(args.seeds) if args.seeds else [args.seed]
        means = []
        for seed in seeds:
            tr = trace(args.scenario, seed, args.every, args.mode, errors=errors, pin=pin)
            means.append(float(np.mean(np.hypot(tr["along"], tr["cross"]))))
            print(f"{args.scenario} seed {seed}: mean horizontal {means[-1]:.3f} m", flush=True)
        print(f"median {float(np.median(means)):.3f} m, worst {max(means):.3f} m "
              f"(without: {args.without or 'none'}; pinned: {args.pin or 'none'})")
        return 0
    tr = trace(args.scenario, args.seed, args.every, args.mode, errors=errors, pin=pin)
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
