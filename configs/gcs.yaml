# Ground-station link (cuv_hil.mavlink.gcs.gcs_params.GcsParams)
connection: udpout:127.0.0.1:14550   # QGroundControl listens on UDP 14550 (QGC docs)
allow_non_loopback: false            # assumed: safe default, the vehicle is not exposed on a network
system_id: 1
component_id: 1                      # QGC/MAVSDK take only component 1 as the autopilot (FIELD_NOTES)
heartbeat_hz: 1.0                    # Hz, heartbeat.md: 1 Hz
gcs_timeout_s: 5.0                   # s, assumed: 5 missed 1 Hz GCS heartbeats (QGC itself uses 3.5 s)
command_dedupe_s: 10.0               # s, assumed: covers QGC's 3 retries x 3 s ack timeout
origin:                              # local NED origin and home: must be the estimate's origin
  lat_deg: -43.615                   # deg; Lyttelton Harbour, the autopilot decoder's origin (default.yaml)
  lon_deg: 172.730                   # deg
  alt_m: 0.0                         # m AMSL of the water surface
rates:                               # Hz, assumed: QGC-typical rates for a slow vehicle
  sys_status_hz: 1.0
  attitude_hz: 10.0
  global_position_int_hz: 5.0
  local_position_ned_hz: 5.0
  vfr_hud_hz: 4.0
  home_position_hz: 0.2
  mission_current_hz: 1.0
  servo_output_raw_hz: 2.0
  battery_status_hz: 1.0
  extended_sys_state_hz: 1.0
mission:
  item_timeout_s: 0.25               # s, mission.md "Timeouts and Retries": 250 ms for items
  retries: 5                         # mission.md: 5 retries
  max_items: 500                     # assumed: far more than any test mission
  max_depth_m: 100.0                 # m, assumed: rated depth of the vehicle
params:
  file: null                         # JSON path for persisted parameter values; null = not persisted
  send_rate_hz: 2000.0               # PARAM_VALUE/s, assumed: 50 params in ~25 ms without flooding a socket
  burst: 20                          # messages back to back, assumed
signing:
  passphrase_file: null              # a file holding the passphrase; key = SHA-256(passphrase) as MAVProxy
  link_id: 0
  unsigned_allowed: [HEARTBEAT, RADIO_STATUS]   # mavlink-devguide signing.md recommendation
