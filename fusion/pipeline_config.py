"""Everything the fusion pipeline is configured with (the daemon and replay fill it in).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fusion.dataset import DatasetMeta, VehicleGeometry
from fusion.ekf import FilterParams
from fusion.integrity import ResetPolicy
from fusion.mcra_params import McraParams


@dataclass(slots=True)
class PipelineConfig:
    """Everything the pipeline needs; :meth:`from_meta` fills it from a dataset's meta.toml."""

    filter: FilterParams = field(default_factory=FilterParams)
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    origin_latitude_deg: float = 1.3483
    origin_longitude_deg: float = 103.6831
    origin_height_m: float = -20.0
    initial_heading_deg: float = 0.0
    # The stationary alignment (at rest, as the data show it) lasts this long; motion before it
    # is complete starts navigation from what it has (at least ``min_alignment_s``), or, with
    # less, from the motion itself.
    alignment_duration_s: float = 60.0
    min_alignment_s: float = 2.0
    # An in-motion start averages this long (s) of specific force, rates and wheel speed.
    moving_window_s: float = 0.5
    # Whether the start pose (origin, initial heading) is also that of an in-motion start. A
    # dataset's meta.toml gives the pose of its first sample: yes. The daemon's initial_pose is
    # where the truck parks: no, so an in-motion start without a saved state or a set_pose
    # knows neither where the truck is nor which way it faces, and says so (fusion.start).
    start_pose_in_motion: bool = True
    imu_rate_hz: float = 200.0
    mcra: bool = True
    mcra_params: McraParams = field(default_factory=McraParams)
    free: bool = False  # free-running INS after alignment (no aiding at all)
    # Poses made per second: the first sample at or after each tick of a fixed grid, as the
    # daemon publishes them (0: a pose at every IMU sample). Between ticks the predictor only
    # keeps what it needs, no pose is built.
    pose_rate_hz: float = 0.0
    reorder_window_s: float = 0.05
    # Covariance propagated every ``cov_every`` IMU samples; the aiding sources tested and
    # fused ``update_rate_hz`` times a second (filter time).
    cov_every: int = 20
    update_rate_hz: float = 10.0
    # An IMU interval longer than this is an outage (bridged by dead reckoning, a reset).
    max_gap_s: float = 0.05
    # The predictor is re-based on the filter every this many filter steps, and after every
    # update (re-basing later only means pre-integrating a little longer).
    rebase_every: int = 10
    # Gain of the running mean square of the predictor's difference from the filter (per
    # re-base, ~20-40 per second).
    predictor_var_gain: float = 0.01
    std_every_s: float = 0.1
    # A KVH sample older than this at update time does not aid the heading.
    yaw_stale_s: float = 0.2
    # The KVH's time stamps' error (s, one sigma): it has no counter of its own, so its lines
    # are stamped at receipt on the host, de-jittered by rate (drivers/timing.py), and a
    # USB-serial adapter's latency varies by milliseconds.
    yaw_time_std_s: float = 0.01
    # No velocity aiding fused for this long while navigating: state DEGRADED.
    degraded_after_s: float = 1.0
    # Stationary detection for ZUPT (extended mode): wheel speed and body rate below these.
    zupt_speed_mps: float = 0.01
    zupt_rate_rad_s: float = 0.02
    # Encoder speeds are averages over the last wheel interval: their time is this much earlier.
    wheel_time_offset_s: float = 0.005
    resets: ResetPolicy = field(default_factory=ResetPolicy)

    @classmethod
    def from_meta(cls, meta: DatasetMeta, mode: str = "paper", mcra: bool = True,
                  free: bool = False) -> PipelineConfig:
        span = meta.alignment_end_s - meta.alignment_start_s
        return cls(
            filter=FilterParams.from_meta(meta, mode),
            vehicle=meta.vehicle,
            origin_latitude_deg=meta.origin.latitude_deg,
            origin_longitude_deg=meta.origin.longitude_deg,
            origin_height_m=meta.origin.height_m,
            initial_heading_deg=meta.initial_heading_deg,
            # The span meta.toml states is how long to align at most; whether the truck stood
            # still, and when, the data say.
            alignment_duration_s=span if span > 0 else 60.0,
            imu_rate_hz=meta.sensors.imu_rate_hz,
            mcra=mcra,
            free=free,
        )
