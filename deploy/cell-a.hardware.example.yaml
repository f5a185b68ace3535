# Cell a on real hardware: copy, fill in, and point LTDOM_CELL_A_CONFIG at the copy
# (docker-compose.hardware.yml). Fields are those of actor/config.py; `hardware` is hardware/factory.py's
# CellConfig: set each device's `kind` to its real driver and give its address and calibration.
cell_id: a
spool_path: /data/cells/a/spool.sqlite
recording: /recordings/cell-a.rrd
recording_id: ltdom-compose
viewer_url: rerun+http://viewer:9876/proxy
hardware:
  kind: sim            # the real-cell kind, once its drivers are configured below
  # arm: {kind: ..., host: 192.0.2.10}
  # camera: {kind: ...}
  # ft: {kind: ..., host: 192.0.2.11}
  # hand: {kind: ..., port: /dev/ttyUSB0}
  # tactile: {kind: ..., port: /dev/ttyACM0}
  # hand_eye: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
