"""cuv_hil.log"""
