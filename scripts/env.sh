# Source me: puts the project's venv and colcon workspace on the environment.
# DDS stays on loopback; ROS_DOMAIN_ID is chosen per run by whoever starts processes
# (the test harness, the demo); 0 is never used here.
_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export VENV="${VENV:-$_repo/.venv}"
export PATH="$VENV/bin:$PATH"
export VIRTUAL_ENV="$VENV"
# The ROS wheels install an ament prefix inside the venv, but nothing puts it on the path.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
if [ -f "$_repo/ros2_ws/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$_repo/ros2_ws/install" . "$_repo/ros2_ws/install/setup.bash"
fi
# Without ros2cli, `ros2 run PKG EXE` has no stand-in: put every package's executables on PATH.
for _lib in "$_repo"/ros2_ws/install/*/lib/*/; do
  case ":$PATH:" in *":${_lib%/}:"*) ;; *) PATH="${_lib%/}:$PATH" ;; esac
done
unset _lib
export PATH
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export REPO_ROOT="$_repo"
unset _repo
