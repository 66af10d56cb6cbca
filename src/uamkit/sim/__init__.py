"""Closed-loop simulation in MuJoCo with the paper's realism: multi-rate control, motor
dynamics and saturation, communication delay, measurement and communication noise."""
