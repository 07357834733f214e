"""Every TOML the project writes reads back as written (tomllib), whatever the strings hold."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from daemon.bench import Bench, BenchOptions, to_toml
from daemon.schema import dumps_toml

# Strings a hand-written writer gets wrong: a newline, a tab, a control character, DEL, a
# character beyond the BMP (JSON escapes it as a surrogate pair, which TOML forbids), quotes
# and backslashes.
AWKWARD = ["two\nlines", "tab\there", "bell\x07", "del\x7f", "emoji \U0001F69A", 'q"uo\\te',
           "plain"]


@pytest.mark.parametrize("text", AWKWARD)
@pytest.mark.parametrize("writer", [dumps_toml, to_toml])
def test_strings_read_back_exactly(writer: object, text: str) -> None:
    data = {"version": 1, "top": text, "table": {"name": text, "list": [text, 1.5, -2],
                                                 "sub": {"flag": True, "x": 0.1}}}
    out = writer(data)  # type: ignore[operator]
    assert tomllib.loads(out) == data


def test_bench_configuration_reads_back(tmp_path: Path) -> None:
    bench = Bench(BenchOptions(workdir=tmp_path / "b\nench", prefix="truck/nav"))
    cfg = bench.config_dict()
    bench.write_config()
    assert tomllib.loads(bench.config_path.read_text()) == cfg
    assert "\n" in cfg["devices"]["imu"]["port"]  # the awkward path made it into a string
