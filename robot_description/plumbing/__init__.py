"""robot_description/plumbing"""
