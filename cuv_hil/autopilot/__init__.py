"""cuv_hil.autopilot"""
