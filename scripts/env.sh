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
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}"
unset _ft_root _ft_u
