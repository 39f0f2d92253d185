"""The shared differentiable renderer."""
