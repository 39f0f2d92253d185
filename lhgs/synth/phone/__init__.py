"""What the phone adds to a room: the lighthouse sweep of true poses, the device's pose drift, auto-
exposure, and the imperfect monocular depth and normal priors at named quality levels."""
