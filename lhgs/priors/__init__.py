"""Monocular priors made for a capture that has none (a real phone export): normals from a
depth map by local plane fits; depth networks and LiDAR maps to come (`lhgs priors`)."""
