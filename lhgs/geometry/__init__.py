"""Camera conventions and rigid-transform helpers shared by data, renderer and inits."""
