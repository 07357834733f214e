"""Options for the whole suite."""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--interpreted", action="store_true",
                     help="run the fusion core from its sources, not the compiled build")


def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("--interpreted"):
        import fusion

        fusion.run_interpreted()
