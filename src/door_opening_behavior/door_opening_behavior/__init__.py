"""The runtime door-opening behaviour: kinematics, planner, door estimate, approach, the trial
sequencer and the door_opener node. Nothing offline lives here (see atrv_trials)."""
