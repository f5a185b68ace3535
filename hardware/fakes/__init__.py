"""Protocol-level fakes of the real devices, for tests and `ltdom cell check --fake`.

Each fake speaks the device's own protocol or library API (UDP RDT, a pseudo-terminal, ur_rtde's method
names, pyrealsense2 frames, OpenCV's VideoCapture), so the real drivers run unchanged against them.
hardware.fakes.rig ties them to a SimWorld so that a whole cell of real drivers behaves like the sim.
"""
