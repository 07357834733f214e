"""``make_readers`` hands the readers the datasheet and vehicle figures they check samples by."""

from __future__ import annotations

from daemon.config import config_from_dict
from daemon.service import make_readers
from drivers.can_transport import WheelReader
from drivers.serial_transport import KvhReader
from drivers.wheels_can import max_step_ticks_at


def test_readers_get_the_yaw_gyro_range_and_the_top_speed() -> None:
    cfg = config_from_dict({"version": 1, "sensors": {"yaw_gyro_range_deg_s": 200.0},
                            "vehicle": {"max_speed_mps": 30.0, "wheel_radius_m": 0.4,
                                        "ticks_per_rev": 1000}})
    readers = make_readers(cfg, None, None)
    try:
        kvh, wheels = readers["yaw_gyro"], readers["wheels"]
        assert isinstance(kvh, KvhReader) and isinstance(wheels, WheelReader)
        assert kvh.codec.max_rate_deg_s == 200.0
        assert wheels.codec.max_step_ticks == max_step_ticks_at(30.0, 0.4, 1000, 0.01)
        assert wheels.ticks_per_rev == 1000
    finally:
        for r in readers.values():
            r.close()
