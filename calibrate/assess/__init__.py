"""calibrate/assess"""
