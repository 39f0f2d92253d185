"""Initializations from features: ARKit+COLMAP triangulation with the device poses held fixed,
and spherical structure from motion with poses of its own, on shared SIFT features and tracks."""
