"""cuv_hil.analysis"""
