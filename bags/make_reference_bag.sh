#!/usr/bin/env bash
# Re-make the reference bag bags/paper_payload_change (see bags/README.md).
#
# Three processes on the built-in DDS runtime, loopback only: `payload-id record` (zstd MCAP,
# bag version 8), the identifier (paper_full_states.yaml, identification.method modal) and the
# simulator (the paper's nonlinear plant, Table 1, tau = 50 sin(3.5 t) for 1.8 s every 5 s,
# 5 % measurement noise, payload 100 kg / 200 kg m^2 -> 150 kg / 300 kg m^2 at t = 10 s, 20 s,
# real time). The simulator waits for both subscribers, so nothing is lost to discovery; the
# identifier and then the recorder are stopped with SIGINT.
#
#   bags/make_reference_bag.sh [OUT]      (default OUT: bags/paper_payload_change; must not exist)
#
# Environment: PYTHON (default: the .venv that `make` creates, else python3), ROS_DOMAIN_ID
# (default 61).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(dirname "$here")"
out="${1:-$here/paper_payload_change}"
default_py=python3
[ -x "$root/.venv/bin/python" ] && default_py="$root/.venv/bin/python"
py="${PYTHON:-$default_py}"
params="$root/msg_configs/paper_full_states.yaml"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-61}" PAYLOAD_ID_DDS_LOOPBACK=1
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}" OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
[ -e "$out" ] && { echo "error: $out exists; remove it first" >&2; exit 2; }
logs="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

"$py" -m payload_id.cli record "$out" --compression zstd --loopback >"$logs/record.log" 2>&1 &
rec=$!; pids+=("$rec")
"$py" -m payload_id.ros.executables identifier --dds --loopback --ros-args \
    --params-file "$params" -p identification.method:=modal >"$logs/identifier.log" 2>&1 &
ident=$!; pids+=("$ident")
"$py" -m payload_id.ros.executables simulator --dds --loopback --ros-args \
    --params-file "$params" -p linear:=false -p noise_level:=0.05 -p seed:=1 \
    -p duration:=20.0 -p real_time_factor:=1.0 -p payload.change_time:=10.0 \
    -p payload.new_mass:=150.0 -p payload.new_inertia:=300.0 \
    -p wait_for_subscribers:=2 -p wait_timeout:=60.0 >"$logs/simulator.log" 2>&1
sleep 1                                   # last samples reach the identifier
kill -INT "$ident"; wait "$ident"         # it publishes its final diagnostics
sleep 1                                   # ... which reach the recorder
kill -INT "$rec"; wait "$rec"
trap - EXIT
cat "$logs/record.log"
tail -n 2 "$logs/simulator.log" "$logs/identifier.log"
"$py" -m payload_id.cli replay "$out" --method modal
du -sh "$out"
