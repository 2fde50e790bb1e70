"""cuv_hil.mission"""
