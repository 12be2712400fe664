#!/usr/bin/env bash
# Create and bring up the virtual CAN interfaces vcan0..vcanN-1 (default 5: enough for ViSHaRD10's buses), so
# the socketcan backend of the hardware-in-the-loop tests and benchmarks runs on this machine's kernel CAN.
# Needs root (or CAP_NET_ADMIN) and the vcan kernel module; existing interfaces are left as they are.
#   sudo scripts/vcan-up.sh [COUNT]
# Remove them again with: for i in 0 1 2 3 4; do sudo ip link delete vcan$i; done
set -euo pipefail
count="${1:-5}"
if ! [[ "$count" =~ ^[1-9][0-9]?$ ]]; then
    echo "vcan-up.sh: COUNT = '$count': allowed 1..99" >&2
    exit 2
fi
if ! ip link add dev vcan-probe type vcan 2>/dev/null; then
    modprobe vcan 2>/dev/null || {
        echo "vcan-up.sh: the vcan kernel module is not available (modprobe vcan failed; in a container, load it on the host)" >&2
        exit 1
    }
else
    ip link delete vcan-probe
fi
for ((i = 0; i < count; i++)); do
    dev="vcan$i"
    if ! ip link show "$dev" >/dev/null 2>&1; then
        ip link add dev "$dev" type vcan
    fi
    ip link set up "$dev"
    echo "$dev up"
done
