# The built-in simulated rig: one in-process sim camera per camera of a clip made with
# `handscan sim generate`, triggered in-process. `make demo` runs a headless session on it:
#   handscand --config deploy/sim-rig.yaml --clip CLIP --data DIR --session NAME --frames N --rate HZ
storage:
  root: /var/lib/handscan        # --data overrides
sim:
  clip: /tmp/handscan-demo/clip  # --clip overrides
  poses: 4                       # poses of the clip held in memory, served in turn
  link: gige                     # each camera's link: gige, 10gige or none
  readout_us: 1000
trigger:
  driver: sim
projector:
  mode: strobed
pipeline:
  threads: 2
  max_in_flight: 16
  set_timeout_ms: 200
  ring: 64
cameras:
  from_clip: true
  driver: sim
  pixel_format: BayerRG8
  exposure_us: 4000
  buffers: 32
