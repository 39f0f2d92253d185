"""Monocular priors made for a capture that has none (a real phone export), `lhgs priors`:
Depth Anything V2 from a local weights folder, the capture's LiDAR maps, and normals from the
depth prior by local plane fits (no weights)."""
