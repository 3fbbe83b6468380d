"""calibrate/simulation"""
