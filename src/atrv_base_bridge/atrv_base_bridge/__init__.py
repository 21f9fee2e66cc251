"""iRobot ATRV base bridge over the rFLEX serial protocol: command mux, watchdog, odometry."""
