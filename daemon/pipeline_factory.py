"""Build the INS pipeline (fusion.pipeline) from the daemon configuration.

Kept apart from the service so that replay of a recording builds exactly the pipeline the
daemon ran, from the configuration text stored in the recording.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from daemon.config import Config


class PipelineUnavailable(RuntimeError):
    """fusion.pipeline is missing or refuses the configuration."""


# daemon config name -> fusion.mcra.McraParams name, where they differ.
_MCRA_RENAMES = {"spectral_floor": "floor", "min_window_frames": "L"}


def _mcra_params(cfg: Config) -> Any:
    from fusion.mcra import McraParams

    known = {f.name for f in dataclasses.fields(McraParams)}
    values = {}
    for f in dataclasses.fields(cfg.fusion.mcra):
        if f.name == "enabled":
            continue
        name = _MCRA_RENAMES.get(f.name, f.name)
        if name in known:
            values[name] = getattr(cfg.fusion.mcra, f.name)
    return McraParams(**values)


def pipeline_from_config(cfg: Config, time_scale: float = 1.0) -> Any:
    """``time_scale``: the bench speed factor; host delays count ``time_scale`` times more in
    device time, so the reorder window grows with it (1 on a truck)."""
    try:
        from fusion.ekf import FilterParams
        from fusion.pipeline import PassThrough, Pipeline, PipelineConfig
    except ImportError as exc:
        raise PipelineUnavailable(f"the INS pipeline is not available: {exc}") from exc
    pose = cfg.initial_pose
    pc = PipelineConfig(
        filter=FilterParams.from_specs(cfg.sensors, cfg.fusion.mode),
        vehicle=cfg.vehicle,
        origin_latitude_deg=pose.latitude_deg,
        origin_longitude_deg=pose.longitude_deg,
        origin_height_m=pose.height_m,
        initial_heading_deg=pose.heading_deg,
        alignment_duration_s=cfg.fusion.alignment_s,
        imu_rate_hz=cfg.sensors.imu_rate_hz,
        mcra=cfg.fusion.mcra.enabled,
    )
    if time_scale > 1.0:
        # On the bench a wheel batch through python-can's slcan over a pty can be held back a
        # few hundred milliseconds on a loaded machine; wait that long (in device time).
        pc.reorder_window_s = max(pc.reorder_window_s, 0.3) * time_scale
        pc.degraded_after_s *= time_scale
    if cfg.fusion.mcra.enabled:
        from fusion.mcra import Mcra

        denoiser: Any = Mcra(_mcra_params(cfg), channels=3, rate_hz=cfg.sensors.imu_rate_hz)
    else:
        denoiser = PassThrough()
    return Pipeline(pc, denoiser)
