"""MuJoCo world of the ATRV door opener and device emulators speaking rFLEX, PowerCube-over-SLCAN
and StandardFirmata on pseudo-terminals.
"""
