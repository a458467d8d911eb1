# Parameters of the demo talker (`visforce run visforce_cli talker`), a ros__parameters file
# for `--params-file` and for `param: [{from: ...}]` in config/launch/talker_listener.launch.yaml.
# `/**` matches the node whatever name or namespace the launch file gives it.
/**:
  ros__parameters:
    message: "visforce says hello"  # text published on chatter (must not be empty)
    rate_hz: 10.0                   # publication rate [Hz], 0.1..1000
