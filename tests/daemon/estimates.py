"""Varied published estimates for tests and benchmarks of the pose's forms."""

from __future__ import annotations

import dataclasses
import random

from fusion.measurements import Estimate, NavState
from fusion.rotation import euler_quat


def varied_estimates(n: int, seed: int, rate_hz: float = 50.0) -> list[Estimate]:
    """``n`` poses at ``rate_hz`` from t = 100 s in which every angle and sigma differs, as on
    a drive (the quaternion a unit one, the sigmas positive)."""
    rng = random.Random(seed)
    names = [f.name for f in dataclasses.fields(Estimate) if f.name not in ("t", "state")]
    out = []
    for i in range(n):
        kw = {k: rng.uniform(-3.0, 3.0) for k in names}
        kw.update({k: abs(v) * 0.1 for k, v in kw.items() if k.startswith("std")})
        kw["qw"], kw["qx"], kw["qy"], kw["qz"] = euler_quat(
            rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-3.0, 3.0))
        out.append(Estimate(t=100.0 + i / rate_hz, state=NavState.NAVIGATING, **kw))
    return out
