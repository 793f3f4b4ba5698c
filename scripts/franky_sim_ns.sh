#!/bin/sh
# Run a command next to a franky-sim Franka simulator, both inside a loopback-only network
# namespace (franky-sim's UDP state socket binds every interface; inside the namespace there
# is only 127.0.0.1). Needs root (or unprivileged user namespaces: set FRANKY_SIM_UNSHARE to
# "unshare -rn").
#
#   scripts/franky_sim_ns.sh ilc-pin run configs/robot/fr3_torque_circle.yaml \
#       --set plant.franka.host=127.0.0.1 --set plant.franka.realtime=ignore
#
# FRANKY_SIM: the simulator's command (default: franky-sim next to this Python, else on PATH);
# FRANKY_SIM_LOG: where its output goes (default: a temporary file, removed at the end).
# The simulator is stopped (by its pid) when the command ends; the command's exit code is
# this script's.
set -eu
if [ "${FRANKY_SIM_INSIDE:-}" != 1 ]; then
    FRANKY_SIM_INSIDE=1 exec ${FRANKY_SIM_UNSHARE:-unshare -n} sh "$0" "$@"
fi
ip link set lo up
sim=${FRANKY_SIM:-franky-sim}
own_log=0
if [ -z "${FRANKY_SIM_LOG:-}" ]; then FRANKY_SIM_LOG=$(mktemp); own_log=1; fi
$sim --hostname 127.0.0.1 -s mujoco >"$FRANKY_SIM_LOG" 2>&1 &
pid=$!
stop() { kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true
         if [ "$own_log" = 1 ]; then rm -f "$FRANKY_SIM_LOG"; fi; }
trap stop EXIT INT TERM
i=0
until grep -q "Connect to the server" "$FRANKY_SIM_LOG"; do
    i=$((i + 1))
    if [ "$i" -gt 300 ] || ! kill -0 "$pid" 2>/dev/null; then
        echo "franky_sim_ns.sh: the simulator did not start within 30 s:" >&2
        cat "$FRANKY_SIM_LOG" >&2
        exit 2
    fi
    sleep 0.1
done
set +e
"$@"
code=$?
exit $code
