"""The trainable Gaussian model: raw parameters under gsplat's names, one Adam per parameter,
the one surgery helper that keeps both in step, and the standard 3DGS ``.ply`` layout.

Data flow: an init's ``PointCloud`` -> ``lhgs.init.gaussians.init_gaussians`` (activated values)
-> ``GaussianModel.from_params`` (raw: log scales, logit opacities) -> training, where
strategies change the set only through ``surgery`` -> ``ply.write_gaussian_ply``.
"""
