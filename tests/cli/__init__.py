"""Tests of pathtracer/cli.py: commands end to end, what they print, fuzzed input."""
