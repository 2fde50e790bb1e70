# The autopilot's view of its sensors in the paper's scenarios: cuv_hil.autopilot.process_params.HilDecoderParams.
# The same values as configs/default.yaml's autopilot.decoder (and sensors/default.yaml).
atmosphere_hpa: 1013.25    # hPa; *assumed*: ISA sea level, as the depth sensor's zero
water_density_kgpm3: 1025.0  # kg/m^3; *assumed*: sea water
gravity_mps2: 9.81         # m/s^2; standard gravity rounded
declination_deg: 24.0      # deg east; *assumed*: Lyttelton, as sensors/default.yaml
origin_lat_deg: -43.615    # deg; Lyttelton Harbour, as sensors/default.yaml
origin_lon_deg: 172.730    # deg
gps_default_sigma_m: 3.0   # m; *assumed*: when HIL_GPS gives no eph
