"""The plane scaffold (LighthouseGS §3.1): per-frame plane segmentation and depth alignment,
multi-view plane consensus and lifting, assembled into one point set (``assembly``); the joint
warp alignment of the depth priors lives in ``warp``."""
