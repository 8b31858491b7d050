"""Tests of pathtracer/core: warps, the Sobol sampler, measures."""
