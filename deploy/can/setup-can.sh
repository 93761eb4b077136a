#!/bin/sh
# Brings a CAN interface up at the vehicle's bit rate, with automatic recovery from bus-off.
#   setup-can.sh [IFACE] [BITRATE]     (defaults: can0 500000, as devices.can.bitrate)
set -eu
iface=${1:-can0}
bitrate=${2:-500000}
ip link set "$iface" down 2>/dev/null || true
ip link set "$iface" type can bitrate "$bitrate" restart-ms 100
ip link set "$iface" txqueuelen 128
ip link set "$iface" up
ip -details link show "$iface"
