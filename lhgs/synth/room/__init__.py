"""The rooms of the synthetic benchmark: analytic surfaces and their ray queries, furniture,
materials and textures, and the five named rooms built from them."""
