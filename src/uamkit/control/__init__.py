"""Hierarchical control (Sec. V): feedback linearization of the flying vehicle, control
allocation to the thrust generators, onboard gimbal PID with rotor mixing, and computed-torque
arm control. Controllers consume reference trajectories; they know nothing of the planner."""
