"""calibrate/solve"""
