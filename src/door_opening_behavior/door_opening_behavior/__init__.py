"""Door kinematics and planner, the door_opener sequencer, the MCAP trial recorder and the
door_trials CLI.
"""
