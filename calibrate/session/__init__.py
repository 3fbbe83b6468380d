"""calibrate/session"""
