"""Tests of pathtracer/materials: every lobe (chi-square, furnace, conventions), the registry, parameters and frames."""
