# shellcheck shell=bash
# Source me:  source env.sh
# Activates .venv, puts the colcon install/ space on the paths, puts every
# install/<pkg>/lib/<pkg> on PATH (so `plant_node --ros-args ...` works by name),
# and sets safe ROS defaults (loopback-only discovery, Fast DDS) unless already set.

if [ -n "${BASH_VERSION:-}" ]; then
    _amb_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
elif [ -n "${ZSH_VERSION:-}" ]; then
    _amb_root="$(cd "$(dirname "${(%):-%x}")" && pwd)"
else
    _amb_root="$(pwd)"
fi
export AMB_ROOT="$_amb_root"

_amb_prepend() {  # _amb_prepend VAR DIR : put DIR first in VAR, without duplicates
    local _var="$1" _dir="$2" _cur
    eval "_cur=\"\${$_var:-}\""
    case ":$_cur:" in *":$_dir:"*) _cur="$(printf '%s' ":$_cur:" | sed "s#:$_dir:#:#g; s#^:##; s#:\$##")" ;; esac
    if [ -n "$_cur" ]; then eval "export $_var=\"\$_dir:\$_cur\""; else eval "export $_var=\"\$_dir\""; fi
}

_amb_venv="$_amb_root/.venv"
if [ -f "$_amb_venv/bin/activate" ]; then
    # shellcheck disable=SC1091
    VIRTUAL_ENV_DISABLE_PROMPT="${VIRTUAL_ENV_DISABLE_PROMPT:-}" . "$_amb_venv/bin/activate"
    # The ros-* wheels ship a .pth bootstrapper that re-execs *every* python
    # process once to set LD_LIBRARY_PATH. Set the same paths up front and mark
    # the bootstrap done, so no re-exec happens (faster start-up, stable pids).
    for _d in "$_amb_venv"/lib/python3*/site-packages/ros_*.libs; do
        [ -d "$_d" ] && _amb_prepend LD_LIBRARY_PATH "$_d"
    done
    _amb_prepend LD_LIBRARY_PATH "$_amb_venv/lib"
    export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
    # keep install/* ahead of .venv when env.sh is sourced again
    case ":${AMENT_PREFIX_PATH:-}:" in *":$_amb_venv:"*) ;; *) _amb_prepend AMENT_PREFIX_PATH "$_amb_venv" ;; esac
    case ":${CMAKE_PREFIX_PATH:-}:" in *":$_amb_venv:"*) ;; *) _amb_prepend CMAKE_PREFIX_PATH "$_amb_venv" ;; esac
else
    echo "env.sh: $_amb_venv is missing; run 'make setup' (scripts/setup.sh) first" >&2
fi

# colcon's install space (AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH, ...)
if [ -z "${AMB_SKIP_INSTALL_SETUP:-}" ] && [ -f "$_amb_root/install/local_setup.bash" ] && [ -n "${BASH_VERSION:-}" ]; then
    case "$-" in *u*) _amb_had_u=1; set +u ;; *) _amb_had_u= ;; esac
    # shellcheck disable=SC1091
    COLCON_CURRENT_PREFIX="$_amb_root/install" . "$_amb_root/install/local_setup.bash"
    [ -n "$_amb_had_u" ] && set -u
    for _d in "$_amb_root"/install/*/lib/*/; do
        _d="${_d%/}"
        case "$_d" in */lib/python*) continue ;; esac
        [ -d "$_d" ] && _amb_prepend PATH "$_d"
    done
fi

# Loopback-only discovery unless the user chose otherwise; Fast DDS by default.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Tiny matrices: BLAS threads only contend for the 2 cores (eigenvalue checks ran ~40x slower threaded).
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
# Line-buffered logs from nodes started as subprocesses.
export PYTHONUNBUFFERED="${PYTHONUNBUFFERED:-1}"

unset _amb_root _amb_venv _d _amb_had_u
unset -f _amb_prepend
