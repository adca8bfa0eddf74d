"""Perception: what the policies build from observations (point clouds; the Gaussian map lives in policies.perception.gaussian_map)."""
