"""calibrate/cli"""
