"""Tests of pathtracer/bench and benchmarks/floor.py."""
