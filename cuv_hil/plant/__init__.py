"""cuv_hil.plant"""
