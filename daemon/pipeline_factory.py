"""Build the INS pipeline (fusion.pipeline) from the daemon configuration.

Kept apart from the service so that replay of a recording builds exactly the pipeline the
daemon ran, from the configuration text stored in the recording.
"""

from __future__ import annotations

from daemon.config import Config
from daemon.timescale import TimeScale
from fusion.ekf import FilterParams
from fusion.navstate import Prior
from fusion.pipeline import Pipeline, PipelineConfig


def pipeline_from_config(cfg: Config, time_scale: TimeScale | None = None,
                         prior: Prior | None = None) -> Pipeline:
    """``time_scale``: the bench's; host delays count that many times more device time, so the
    reorder window and the KVH stamps' error grow with it (1 on a truck). ``prior``: a saved
    state to start from."""
    pose = cfg.initial_pose
    pc = PipelineConfig(
        filter=FilterParams.from_specs(cfg.sensors, cfg.fusion.mode, cfg.vehicle,
                                       pose.position_std_m, pose.heading_std_deg),
        vehicle=cfg.vehicle,
        origin_latitude_deg=pose.latitude_deg,
        origin_longitude_deg=pose.longitude_deg,
        origin_height_m=pose.height_m,
        initial_heading_deg=pose.heading_deg,
        alignment_duration_s=cfg.fusion.alignment_s,
        # initial_pose is where the truck parks: no pose for a start on the road.
        start_pose_in_motion=False,
        imu_rate_hz=cfg.sensors.imu_rate_hz,
        mcra=cfg.fusion.noise_reduction == "mcra",
        mcra_params=cfg.fusion.mcra,
        pose_rate_hz=cfg.zenoh.pose_rate_hz,
    )
    if time_scale is not None:
        pc.reorder_window_s = time_scale.device_duration(pc.reorder_window_s)
        pc.yaw_time_std_s = time_scale.device_duration(pc.yaw_time_std_s)
    return Pipeline(pc, prior=prior)
