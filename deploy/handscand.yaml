# handscand on the rig: the configuration systemd/handscand.service starts it with
# (installed as SYSCONFDIR/handscan/handscand.yaml, /etc/handscan with a /usr prefix or
# -DCMAKE_INSTALL_SYSCONFDIR=/etc). Keys and defaults: docs/capture.md; relative paths are
# relative to this file. A bad key stops the daemon with a message naming the key and the
# value: `journalctl -u handscand -b`.
storage:
  root: /var/lib/handscan           # the unit's StateDirectory: sessions/ go here
store:
  codec: raw                        # raw or lz4
  roots: []                         # further disks beside storage.root (the unit's
                                    # ReadWritePaths= must list them too)
  budget_mb: 2048                   # frames held waiting for the disks
  direct_io: true
calibration: rig.yaml               # the rig's calibration, beside this file; copied into
                                    # each session
hand_model: hand.yaml               # the marker stage's hand model and reference pose
trigger:
  driver: gpiod                     # the unit's DeviceAllow= lets it open /dev/gpiochip*
  chip: gpiochip0
  camera_line: 17
  projector_line: 18
  pulse_us: 100
  active_low: false
projector:
  mode: strobed
pipeline:
  threads: 2
  max_in_flight: 16
  set_timeout_ms: 200
  ring: 64
  realtime: true                    # SCHED_FIFO + mlockall (the unit grants CAP_SYS_NICE and
                                    # LimitMEMLOCK=infinity)
  stages: [frame-stats, markers]

# The gRPC service (Control, Monitor, Results) and the metrics page.
service:
  # unix:PATH (mode 0660, group socket_group; in the unit's RuntimeDirectory) or HOST:PORT
  # (a network address needs tls and tokens).
  listen: unix:/run/handscan/handscand.sock
  socket_group: handscan            # members may connect; `usermod -aG handscan NAME`
  # Over the network: certificates and tokens made with make-credentials.sh (installed in
  # DATADIR/handscan), e.g.
  #   make-credentials.sh --out /etc/handscan/credentials --host rig.lab \
  #       --token alice:operator --token wall:viewer --client alice
  # listen: 0.0.0.0:50051
  # tls:
  #   cert: credentials/server.crt
  #   key: credentials/server.key
  #   client_ca: credentials/ca.crt   # set: clients must present a certificate it signed
  # tokens: credentials/tokens        # NAME ROLE SHA256 lines; clients send the token itself
  # Prometheus text at http://HOST:PORT/metrics (plain HTTP: bind it to a trusted address);
  # empty or absent: off.
  # metrics: 127.0.0.1:9464
  # The rig's web page (docs/web.md): loopback may be plain HTTP; any other address needs the
  # tls and tokens above, or handscand refuses to start. Empty or absent: off.
  # web: 127.0.0.1:8080
  max_streams: 16                   # WatchStatus + WatchResults streams at once

# One entry per camera of the rig (39 on the full rig); names match rig.yaml. `id` is the
# camera's serial, user id or IP address (`arv-tool-0.8` lists them).
cameras:
  - {name: cam_00, driver: aravis, id: "192.168.10.100", role: scanner, width: 1600,
     height: 1200, pixel_format: BayerRG8, exposure_us: 4000, gain_db: 0, trigger: line,
     trigger_line: Line0, buffers: 32, packet_socket: true, packet_resend: true}
  - {name: cam_01, driver: aravis, id: "192.168.10.101", role: marker, width: 1600,
     height: 1200, pixel_format: BayerRG8, exposure_us: 4000, gain_db: 0, trigger: line,
     trigger_line: Line0, buffers: 32, packet_socket: true, packet_resend: true}
  # - {name: cam_02, ...} up to cam_38
