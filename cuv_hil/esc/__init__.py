"""cuv_hil.esc"""
