"""Robot-side trial recorder: one MCAP bag per door-opening trial."""
