"""pybullet's build-time banner is not printed by knotplan."""

import subprocess
import sys


def test_no_banner_on_either_stream() -> None:
    out = subprocess.run(
        [sys.executable, "-c", "import knotplan.sim.world; print('ok')"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout == "ok\n"
    assert out.stderr == ""
