# Noise-free sensors: default.yaml with every sigma set to 0 (rates, field, water, origin as there).
# For checking control and estimation against the truth without sensor noise.
# cuv_hil.plant.sensor_params.SensorParams.
# Every number: unit, source (paper section / table, or *assumed*: reason).

gravity_mps2: 9.81          # m/s^2; *assumed*: standard gravity rounded, the value the plant's dynamics use

imu:                        # MicroStrain 3DM-GX1 figures of the paper (sec. 3, R of the EKF)
  rate_hz: 250.0            # Hz; *assumed*: PX4 HIL_SENSOR lockstep cadence, every 4000 us (FIELD_NOTES)
  gyro_sigma_rads: 0.0      # noise-free
  accel_sigma_mps2: 0.0     # noise-free

mag:
  rate_hz: 250.0            # Hz; *assumed*: one fresh field vector in every HIL_SENSOR message
  heading_sigma_rad: 0.0    # noise-free
  field_total_gauss: 0.55   # gauss; *assumed*: ~55,000 nT at Lyttelton (order of the WMM value)
  inclination_deg: -69.0    # deg, positive down; *assumed*: field dips ~69 deg upward at Lyttelton (WMM order)
  declination_deg: 24.0     # deg, east positive; *assumed*: ~24 deg E at Lyttelton (WMM order).
                            # The autopilot must add it: true heading = geo.heading_from_mag(field, +24 deg in rad)

pressure:
  rate_hz: 50.0             # Hz; *assumed*: a typical rate for an MS5837-class depth sensor
  sigma_hpa: 0.0            # noise-free
                            # resolution, for flow noise on the port
  atmosphere_hpa: 1013.25   # hPa; *assumed*: ISA standard sea-level pressure
  water_density_kgpm3: 1025.0   # kg/m^3; *assumed*: typical sea water (sea chests of ships in port)
  water_temperature_degc: 12.0  # degC; *assumed*: roughly the annual mean sea temperature at Lyttelton

dvl:                        # the paper's "velocity sensor"
  rate_hz: 10.0             # Hz; *assumed*: a typical DVL ping rate
  sigma_mps: 0.0            # noise-free

gps:                        # only at the surface
  rate_hz: 5.0              # Hz; *assumed*: HIL_GPS at 5-10 Hz is what PX4 expects (FIELD_NOTES)
  origin:                   # local NED (0, 0): Lyttelton Harbour / Whakaraupo, in the harbour water;
    lat_deg: -43.615        # deg; coordinates of the harbour in en.wikipedia.org/wiki/Lyttelton_Harbour
    lon_deg: 172.730        # deg; (43 deg 36' 54" S, 172 deg 43' 48" E)
  surface_depth_m: 0.3      # m; *assumed*: the antenna on top of the hull clears the water above this depth
  horizontal_sigma_m: 0.0   # noise-free
  vertical_sigma_m: 0.0     # noise-free
  velocity_sigma_mps: 0.0   # noise-free
  satellites: 10            # count; *assumed*: open sky over the harbour
