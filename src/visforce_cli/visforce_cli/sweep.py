"""`visforce sweep SPEC.yaml [options]`: the sweep runner of the workspace's experiments.

The CLI stays generic ROS tooling (it imports none of the papers' packages): this command is
``visforce run visforce_bringup sweep ...``, the executable found through the ament index as
``ros2 run`` finds it, every argument passed through and Ctrl-C forwarded (an interrupted
sweep resumes from its table). ``visforce sweep --help`` prints the runner's own options.
"""

from __future__ import annotations

from visforce_cli import run

PACKAGE, EXECUTABLE = "visforce_bringup", "sweep"


def main(argv: list[str]) -> int:
    return run.main([PACKAGE, EXECUTABLE, *argv])
