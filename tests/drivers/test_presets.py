"""The preset registry: one list of names that the configuration and the codecs share."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields

import pytest

from daemon.config import ConfigError, ImuDevice, YawGyroDevice, config_from_dict
from drivers import kvh, layout
from drivers.presets import IMU_PRESETS, YAW_GYRO_PRESETS


def test_codecs_define_exactly_the_registered_presets() -> None:
    assert tuple(layout.PRESETS) == IMU_PRESETS
    assert tuple(kvh.CODECS) == YAW_GYRO_PRESETS
    for name in IMU_PRESETS:
        assert layout.get_layout(name).name == name
    for name in YAW_GYRO_PRESETS:
        assert kvh.make_kvh_codec(name).preset == name


def test_configuration_takes_its_choices_from_the_registry() -> None:
    def choices(cls: type) -> object:
        return next(f.metadata["choices"] for f in fields(cls) if f.name == "preset")

    assert choices(ImuDevice) is IMU_PRESETS
    assert choices(YawGyroDevice) is YAW_GYRO_PRESETS
    assert ImuDevice().preset == IMU_PRESETS[0]
    with pytest.raises(ConfigError, match=r"devices\.yaw_gyro\.preset.*dsp-binary"):
        config_from_dict({"version": 1, "devices": {"yaw_gyro": {"preset": "dsp-9000"}}})


def test_registry_imports_nothing_heavy() -> None:
    code = ("import sys, drivers.presets; "
            "heavy = [m for m in ('numpy', 'cantools', 'can', 'serial') if m in sys.modules]; "
            "print(heavy); sys.exit(1 if heavy else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stdout + done.stderr
