"""Flying for real: the rig file, the links to motion capture, Crazyflie radios and Dynamixel
servos (the ``[rig]`` extra), the real-time remote-PC loop (``uamkit fly``) with its safety,
MCAP logs, and the twin that stands in for the hardware (``uamkit twin``)."""
