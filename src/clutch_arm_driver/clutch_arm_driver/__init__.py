"""SCHUNK PowerCube (CAN) arm driver with solenoid clutches and magnet through a StandardFirmata
I/O bridge.
"""
