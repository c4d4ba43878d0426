storage: {root: data}
store: {roots: [disk1, /mnt/disk2], codec: lz4, segment_mb: 64, budget_mb: 256, compress_threads: 2, direct_io: false, sync_ms: 500}
trigger: {driver: wire, socket: /run/handscan/trigger.sock}
projector: {mode: every_nth, every: 3}
sim: {poses: 2, link: 10gige, readout_us: 500, width: 320, height: 240}
pipeline: {threads: 1, max_in_flight: 4, set_timeout_ms: 100, ring: 8, realtime: false, arm_ms: 0, stages: [frame-stats, oneshot]}
service:
  listen: 127.0.0.1:50051
  socket_group: ""
  tls: {cert: server.crt, key: server.key, client_ca: ca.crt}
  tokens: tokens.txt
  metrics: 127.0.0.1:9100
  max_streams: 4
cameras:
  - name: cam_00
    driver: sim
    role: scanner
    width: 320
    height: 240
    pixel_format: Mono8
    exposure_us: 2000
    gain_db: 3.5
    white_balance_red: 1.2
    white_balance_blue: 0.9
    trigger: software
    buffers: 8
    faults: {drop: 0.01, corrupt: 0.001, seed: 7, lost_from: 10, lost_until: 20, stall_from: -1, stall_until: -1, stall_ms: 50}
  - {name: cam_01, driver: aravis, id: "192.168.10.101", role: marker, offset_x: 8, offset_y: 4, packet_size: 8192, packet_delay: 1000, packet_socket: false, packet_resend: false, trigger_line: Line1}
