"""Trajectory optimization on virtual kinematic chains (Sec. IV-B): the problem and its
terms, a TrajOpt-style sequential convex solver, seeds, and an independent verifier."""
