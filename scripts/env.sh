# Source this file (". scripts/env.sh") for a shell in which the suite runs: the venv, the
# colcon install overlay, and DDS held on loopback. It does not run the set-up; scripts/setup does.
_ft_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
# shellcheck disable=SC1091
. "$_ft_root/.venv/bin/activate"
# local_setup.bash reads unset variables; relax nounset while it runs.
case $- in *u*) _ft_u=1; set +u ;; *) _ft_u=0 ;; esac
# shellcheck disable=SC1091
. "$_ft_root/install/local_setup.bash"
[ "$_ft_u" = 1 ] && set -u
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$VIRTUAL_ENV"
# The command-line tools (fingertip-sim, fingertip-bench, fingertip-detect, fingertip-detect-eval,
# fingertip-trials) on PATH.
export PATH="$_ft_root/install/fingertip_model/lib/fingertip_model:$_ft_root/install/fingertip_sensors/lib/fingertip_sensors:$PATH"
# No DDS traffic may leave loopback on these machines; a caller may pick its own domain.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain of this shell's own: the first of 1..100 that no test session (conftest.py takes the
# same lock files) or other shell holds. The lock lives as long as this shell or anything it
# started, so two people's runs on one machine never see each other's nodes.
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
    for _ft_d in $(seq 1 100); do
        exec {_ft_fd}>"${TMPDIR:-/tmp}/fingertip-ros-domain-$_ft_d.lock" || continue
        if flock -n "$_ft_fd"; then
            export ROS_DOMAIN_ID=$_ft_d FINGERTIP_DOMAIN_LOCK_FD=$_ft_fd
            break
        fi
        exec {_ft_fd}>&-
    done
    [ -n "${ROS_DOMAIN_ID:-}" ] || echo "env.sh: every ROS_DOMAIN_ID in 1..100 is held; set one yourself" >&2
fi
unset _ft_root _ft_u _ft_d _ft_fd
