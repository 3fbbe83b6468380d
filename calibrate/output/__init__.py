"""calibrate/output"""
