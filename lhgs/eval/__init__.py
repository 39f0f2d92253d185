"""Evaluation: metrics, computed from images and poses saved on disk by one scoring path
for every method.

Image quality: ``image_metrics`` (PSNR, SSIM as scikit-image computes it) and ``lpips``
(LPIPS with the AlexNet trunk, weights loaded from configured files). Geometry:
``depth_metrics`` (AbsRel of rendered z-depth) and ``pose_metrics`` (camera pose errors
after removing the gauge). Photometry: ``tone_metrics`` (learned per-frame tone against
the recorded exposure).
"""
