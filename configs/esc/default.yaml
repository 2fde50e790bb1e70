# The CAN bus, the six emulated ESC nodes and the PWM -> DroneCAN gateway.
# Behaviour of a node: docs/esc_node.md. Every number: unit, source.

backend: python              # python | firmware (the C node of firmware_proto/, same frames bit for bit)

bus:
  interface: virtual         # any python-can interface: virtual or inproc (one process; inproc is ours, a copy per frame instead of per receiver), socketcan, udp_multicast (netns only)
  channel: cuv-hil           # virtual/inproc: any name shared by the bus users
  bitrate_bps: null          # virtual/inproc/udp_multicast have none; socketcan takes it from `ip link`

bank:
  node_ids: [21, 22, 23, 24, 25, 26]   # ESC index 0 HL, 1 HR, 2 VFL, 3 VFR, 4 VBL, 5 VBR (DESIGN.md); *assumed*: free IDs above the gateway's
  node:
    ramp_rate_raw_per_s: 32764         # raw units/s = 400 %/s, full scale in 0.25 s; *assumed* (docs/esc_node.md)
    command_timeout_us: 500000         # us; *assumed*: typical DroneCAN ESC command timeout (docs/esc_node.md)
    status_period_us: 100000           # us = 10 Hz esc.Status; *assumed*: ArduPilot/PX4 ESC telemetry rate
    node_status_period_us: 1000000     # us = 1 Hz NodeStatus; DroneCAN spec MAX_BROADCASTING_PERIOD_MS = 1000
    command_source_node_ids: []        # empty: any node but the ESC itself may command
  motor:                               # *assumed* model (cuv_hil/esc/motor.py), basis: Blue Robotics T200 charts
    battery_voltage_v: 14.8            # V; 4S Li-ion/LiPo nominal; *assumed*
    battery_resistance_ohm: 0.02       # ohm; *assumed*: pack + wiring internal resistance of a 4S pack
    full_thrust_current_a: 21.0        # A at full thrust; T200 ~17 A at 12 V, ~24 A at 16 V, interpolated to 14.8 V; *assumed*
    idle_current_a: 0.1                # A; *assumed*: ESC quiescent draw
    full_thrust_rpm: 3500.0            # rpm at full thrust; *assumed*: the order of a T200 at 14.8 V (not checked against its charts here)
    winding_resistance_ohm: 0.08       # ohm; *assumed*: outrunner of the T200's size
    thermal_resistance_k_per_w: 0.5    # K/W winding to water; *assumed*: water-cooled flooded motor
    thermal_time_constant_s: 60.0      # s; *assumed*
    ambient_temperature_k: 288.15      # K = 15 degC water; *assumed*

gateway:
  node_id: 10                          # the gateway's DroneCAN node ID; *assumed*
  pwm_min_us: 1100.0                   # us = -100 % duty (DESIGN.md)
  pwm_neutral_us: 1500.0               # us = 0 % (DESIGN.md)
  pwm_max_us: 1900.0                   # us = +100 % (DESIGN.md)
  channel_to_esc: [0, 1, 2, 3, 4, 5]   # PWM channel i -> ESC index; *assumed*: straight through
  reversed: [false, false, false, false, false, false]   # per channel; *assumed*: none reversed
