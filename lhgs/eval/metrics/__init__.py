"""The metrics, each a pure function of arrays saved on disk (renders, depths, poses, tones).

Image quality: ``image_metrics`` (PSNR, SSIM as scikit-image computes it, on ``ssim``'s map) and
``lpips`` (LPIPS with the AlexNet trunk, weights loaded from configured files). Geometry:
``depth_metrics`` (AbsRel of rendered z-depth), ``pose_metrics`` (camera pose errors after
removing the gauge) and ``prior_metrics`` (a capture's priors against its truth). Photometry:
``tone_metrics`` (learned per-frame tone against the recorded exposure). ``metric_table``: every
reported metric, its direction and unit.
"""
