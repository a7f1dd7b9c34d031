"""Fixtures for tests that talk DDS (see _harness.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from _harness import Processes, RosSession, configure_ros_environment, stop


def pytest_configure(config: pytest.Config) -> None:
    # Before any test (and before rclpy creates a context): this run's domain, localhost discovery, HOME.
    configure_ros_environment()
    # rosidl_parser (imported when rclpy creates a node) uses a lark that imports the deprecated sre_*.
    config.addinivalue_line("filterwarnings", "ignore:module 'sre_:DeprecationWarning")


@pytest.fixture(scope="session")
def ros_domain() -> int:
    """The ROS_DOMAIN_ID of this test run (also in os.environ, so children inherit it)."""
    return configure_ros_environment()


@pytest.fixture
def ros(ros_domain: int) -> Iterator[RosSession]:
    """An rclpy context for this test, spinning in a background thread; closed cleanly afterwards."""
    session = RosSession()
    try:
        yield session
    finally:
        session.close()


@pytest.fixture
def processes(tmp_path: Path, ros_domain: int) -> Iterator[Processes]:
    """Node processes for one test; any still running at the end is stopped (SIGINT first)."""
    group = Processes(tmp_path / "logs")
    yield group
    leftovers = [stop(p) for p in group.started if p.alive()]
    unclean = [r for r in leftovers if not r.clean]
    assert not unclean, "node processes did not stop cleanly:\n" + "\n".join(map(str, unclean))
