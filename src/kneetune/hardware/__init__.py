"""The hardware path: an Open-Source Leg (or the virtual leg behind its SDK): control, tuner and watchdog processes."""
