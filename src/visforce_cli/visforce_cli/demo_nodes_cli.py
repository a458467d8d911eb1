"""``python -m visforce_cli.demo_nodes_cli talker|listener [--ros-args ...]`` (for tests)."""

import sys

from visforce_cli.demo_nodes import listener_main, talker_main

if __name__ == "__main__":
    which = sys.argv[1] if len(sys.argv) > 1 else ""
    mains = {"talker": talker_main, "listener": listener_main}
    if which not in mains:
        sys.exit("usage: python -m visforce_cli.demo_nodes_cli talker|listener [--ros-args ...]")
    sys.exit(mains[which]([sys.argv[0]] + sys.argv[2:]))
