"""Numeric core of C3RC Reflections: numpy only, no bpy, importable and testable without Blender.

Units are Blender units (metres by default); arrays are float32 or float64 as given, points are
rows of shape (..., 3).
"""
