# Override: cell a drives a real cell (docs/hardware.md) instead of the simulation.
#
#   cp deploy/cell-a.hardware.example.yaml /etc/ltdom/cell-a.yaml   # then fill in your cell's addresses
#   export LTDOM_CELL_A_CONFIG=/etc/ltdom/cell-a.yaml
#   docker compose -f docker-compose.yml -f docker-compose.hardware.yml up --build
#
# The image gets the hardware extras (ur_rtde, pyrealsense2, pyserial). The UR5 (RTDE, dashboard, valve
# outputs) and the Net F/T box are reached over the lab network; the RealSense camera over USB; the two
# fingertip cameras as video devices (their /dev/v4l/by-id names resolve inside the container); a serial
# valve board, if the hand uses one, as a tty. Device nodes default to the usual ones: override them below.
services:
  cell-a:
    image: ltdom:hw
    build:
      context: .
      args:
        EXTRAS: hw
    configs:
      - source: cell-a-hardware
        target: /etc/ltdom/cell-a.yaml
    devices:
      - "${LTDOM_TACTILE_INDEX_DEVICE:-/dev/video2}:${LTDOM_TACTILE_INDEX_DEVICE:-/dev/video2}"
      - "${LTDOM_TACTILE_THUMB_DEVICE:-/dev/video4}:${LTDOM_TACTILE_THUMB_DEVICE:-/dev/video4}"
      - "${LTDOM_HAND_SERIAL:-/dev/ttyACM0}:${LTDOM_HAND_SERIAL:-/dev/ttyACM0}"
    volumes:
      - "/dev/v4l:/dev/v4l:ro"
      - "/dev/bus/usb:/dev/bus/usb"
    device_cgroup_rules:
      - "c 189:* rmw"  # USB (RealSense)
      - "c 81:* rmw"   # video4linux
    group_add:
      - video
      - dialout
    stop_grace_period: 60s

configs:
  cell-a-hardware:
    file: ${LTDOM_CELL_A_CONFIG:?set LTDOM_CELL_A_CONFIG to cell a's hardware config (deploy/cell-a.hardware.example.yaml)}
