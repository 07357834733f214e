"""The device presets by name: what configuration validation and the codecs agree on.

No heavy imports here (the configuration loads it): ``drivers.layout`` defines the IMU frame
layouts and ``drivers.kvh`` the yaw-gyro codecs under these names; tests check they match.
"""

from __future__ import annotations

#: IMU frame layouts (``drivers.layout.PRESETS``); the first is the default.
IMU_PRESETS: tuple[str, ...] = ("dmars-19", "kvh-format-a")
#: KVH DSP-5000 output formats (``drivers.kvh.make_kvh_codec``); the first is the default.
YAW_GYRO_PRESETS: tuple[str, ...] = ("dsp-ascii", "dsp-binary")
