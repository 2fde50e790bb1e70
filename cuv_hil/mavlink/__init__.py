"""cuv_hil.mavlink"""
