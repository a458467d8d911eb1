# The talker/listener demo graph, in the ROS 2 YAML launch format: the same file runs with
#   visforce launch config/launch/talker_listener.launch.yaml rate:=20.0
#   visforce launch visforce_bringup talker_listener.launch.yaml
#   ros2 launch visforce_bringup talker_listener.launch.yaml      (on a full ROS 2 install)
# The talker reads config/talker.yaml (installed in share/visforce_bringup/config/), then
# rate_hz from the `rate` argument; both nodes talk on `topic` instead of `chatter`.
launch:
- arg: {name: rate, default: "10.0", description: "talker publication rate [Hz]"}
- arg: {name: topic, default: "/demo/words", description: "topic the talker publishes on"}
- node:
    pkg: visforce_cli
    exec: talker
    name: talker
    output: screen
    param:
    - {from: "$(find-pkg-share visforce_bringup)/config/talker.yaml"}
    - {name: rate_hz, value: $(var rate)}
    remap:
    - {from: chatter, to: $(var topic)}
- node:
    pkg: visforce_cli
    exec: listener
    name: listener
    output: screen
    remap:
    - {from: chatter, to: $(var topic)}
