"""Camera models and Gaussian geometry: the covariance of a Gaussian, its EWA projection through a
pinhole or an equirectangular camera, and the screen-space footprint both share."""
