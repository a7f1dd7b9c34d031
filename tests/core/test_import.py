"""exo_core imports and stays free of ROS."""

import subprocess
import sys


def test_import_exo_core() -> None:
    import exo_core

    assert exo_core.__name__ == "exo_core"


def test_exo_core_does_not_import_rclpy() -> None:
    code = "import exo_core, sys; assert 'rclpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
