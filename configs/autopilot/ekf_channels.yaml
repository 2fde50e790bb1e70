# The EKF's measurement channels: R of eq. (27), one diagonal entry each (sequential scalar updates),
# with their innovation gates. cuv_hil.autopilot.params.EkfChannels.

heading:        {sigma: 0.0489, gate_chi2: 25.0, reset_after_rejections: 50}   # rad; eq. (27) (3DM-GX1 2.8 deg)
yaw_rate:       {sigma: 0.0401, gate_chi2: 25.0, reset_after_rejections: 50}   # rad/s; eq. (27) (2.3 deg/s)
surge_velocity: {sigma: 1.0,    gate_chi2: 25.0, reset_after_rejections: 10}   # m/s; eq. (27) ("1 m/s")
surge_accel:    {sigma: 0.1,    gate_chi2: 25.0, reset_after_rejections: 50}   # m/s^2; eq. (27)
position:       {sigma: 1.5,    gate_chi2: 25.0, reset_after_rejections: 5}    # m, floor under a fix's own sigma;
                                   # *assumed*: consumer GNSS. Gates: *assumed*: 5 sigma (chi2 25) -- one false
                                   # rejection in ~1.7e6 scalar updates (~2 h at 250 Hz); resets: *assumed*:
                                   # ~0.2 s of IMU, 1 s of DVL or GPS in a row that disagree re-initialise
