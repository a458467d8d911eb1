# Source me: `source scripts/env.sh`. Gives this shell the venv, the built workspace and a
# DDS configuration that never leaves the machine.
_vf_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
export VISFORCE_ROOT="$_vf_root"
export VISFORCE_ENV=1
# DDS discovery stays on loopback: nothing leaves the machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Fast DDS defaults: a 50 ms heartbeat for reliable writers (config/fastdds.xml says why).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_vf_root/config/fastdds.xml}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
export PYTHONUNBUFFERED=1
if [ -z "${VIRTUAL_ENV:-}" ] && [ -f "$_vf_root/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$_vf_root/.venv/bin/activate"
fi
export AMENT_PREFIX_PATH="$_vf_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_vf_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_vf_root/install/setup.bash" ] && [ -n "${BASH_VERSION:-}" ]; then
  # colcon's setup script extends AMENT_PREFIX_PATH, PYTHONPATH and LD_LIBRARY_PATH.
  COLCON_TRACE= . "$_vf_root/install/setup.bash"
fi
unset _vf_root
