# Override: cell a drives real hardware instead of the simulation.
#
#   export LTDOM_CELL_A_CONFIG=/etc/ltdom/cell-a.hardware.yaml   # the lab's config for cell a (host path)
#   docker compose -f docker-compose.yml -f docker-compose.hardware.yml up --build
#
# The config file is an ActorConfig (actor/config.py) whose `hardware` section names the real device kinds and
# their settings (hardware/factory.py); deploy/cell-a.hardware.example.yaml is a starting point. The image is
# built with the hardware extras (ur_rtde, pyrealsense2, pyserial). Device paths default to the usual ones;
# override them with the variables below. The arm and the F/T sensor are reached over the lab network.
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
      - "${LTDOM_HAND_SERIAL:-/dev/ttyUSB0}:/dev/ttyUSB0"
      - "${LTDOM_TACTILE_SERIAL:-/dev/ttyACM0}:/dev/ttyACM0"
      - "/dev/bus/usb:/dev/bus/usb"
    device_cgroup_rules:
      - "c 189:* rmw"
    group_add:
      - dialout
      - plugdev
    stop_grace_period: 60s

configs:
  cell-a-hardware:
    file: ${LTDOM_CELL_A_CONFIG:?set LTDOM_CELL_A_CONFIG to cell a's hardware config file}
