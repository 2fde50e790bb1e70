# The shipped run config: cuv_hil.system.RunConfig. `cuv-hil run` and `cuv-hil demo` use it.
# Every number: unit and source (paper section / table, or *assumed*: reason).

seed: 1                        # the run's one seed; SeedSequence(seed).spawn -> sensors, environment
duration_s: 60.0               # s of simulated time; *assumed*: long enough for the demo profile below
timing: lockstep               # lockstep (the plant is the clock) or realtime
speed: 1.0                     # x real time, realtime only
dynamics: decoupled            # the paper's decoupled model (sec. 2.8); sixdof for the full model

vehicle: vehicle/canterbury.yaml
environment: environment/still_water.yaml   # the paper's runs have no current
sensors: sensors/default.yaml
# esc: the defaults of cuv_hil.esc.params (virtual CAN bus, python ESC nodes)
log: log.yaml                  # the flight log's flushes and segments (cuv_hil.log.log_params)

bridge:
  link: udpout:127.0.0.1:14560 # PX4's simulator port (FIELD_NOTES); the plant sends first, the autopilot listens
  tick_hz: 250.0               # Hz; PX4 HIL_SENSOR cadence, 4000 us (FIELD_NOTES)
  failsafe_timeout_s: 0.5      # s of simulated time without a usable actuator message -> zero thrust (issue 4)
  peer_timeout_s: 5.0          # s wall time a lockstep tick waits; *assumed*: far above any scheduling hiccup
  startup_timeout_s: 30.0      # s wall time for the autopilot to start; *assumed*: a cold Python start on a busy host

autopilot:
  link: udpin:127.0.0.1:14560
  initial_mode: MANUAL         # flies the scripted profile below, open loop (`cuv-hil demo` flies configs/demo.yaml)
  startup_timeout_s: 60.0      # s wall time to the first HIL_SENSOR; *assumed*: the plant may be started by hand
  peer_timeout_s: 5.0          # s wall time of silence counted as "plant lost"
  navigation: autopilot/default.yaml
  gcs: gcs.yaml                # ground-station link: udpout:127.0.0.1:14550, where QGroundControl listens; null = none
  gcs_loss_action: surface     # GCS heartbeat lost while armed: surface or continue; *assumed*: ArduSub's FS_GCS_ENABLE surface
  gcs_time: wall               # GCS heartbeats and timeouts in wall time: lockstep may outrun a real ground station
  esc_timeout_s: 0.5           # s without a fresh ESC_STATUS -> that ESC is dead; *assumed*: 5 missed 10 Hz statuses
  decoder:                     # the autopilot's own view of its sensors (same values as sensors/default.yaml)
    atmosphere_hpa: 1013.25    # hPa; *assumed*: ISA sea level, as the depth sensor's zero
    water_density_kgpm3: 1025.0  # kg/m^3; *assumed*: sea water
    gravity_mps2: 9.81         # m/s^2; standard gravity rounded
    declination_deg: 24.0      # deg east; *assumed*: Lyttelton, as sensors/default.yaml
    origin_lat_deg: -43.615    # deg; Lyttelton Harbour, as sensors/default.yaml
    origin_lon_deg: 172.730    # deg
    gps_default_sigma_m: 3.0   # m; *assumed*: when HIL_GPS gives no eph
  manual:
    max_thrust_n: 42.55        # N per thruster at full stick; sec. 2.8 full thrust (0.446*100 - 2.05)
    manual_control_timeout_s: 0.5  # s; *assumed*: ArduSub treats a pilot input older than this as lost
    profile:                   # scripted open-loop thrusts, N, HL HR VFL VFR VBL VBR; *assumed*: a demo sortie
      - {start_s: 0.0,  thrust_n: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}       # settle at the surface
      - {start_s: 2.0,  thrust_n: [0.0, 0.0, 4.0, 4.0, 4.0, 4.0]}       # dive (vertical thrust down)
      - {start_s: 8.0,  thrust_n: [30.0, 30.0, 1.5, 1.5, 1.5, 1.5]}     # cruise ahead, just heavier than buoyant
      - {start_s: 25.0, thrust_n: [30.0, 10.0, 1.5, 1.5, 1.5, 1.5]}     # turn to starboard
      - {start_s: 35.0, thrust_n: [30.0, 30.0, 1.5, 1.5, 1.5, 1.5]}     # straight again
      - {start_s: 50.0, thrust_n: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}       # stop: positive buoyancy brings it up
