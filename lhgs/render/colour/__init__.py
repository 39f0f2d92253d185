"""What each Gaussian contributes besides its shape: view-dependent colour from spherical
harmonics and camera-frame normals, each in plain torch and as one fused compiled pass."""
