"""calibrate/targets/carpet"""
