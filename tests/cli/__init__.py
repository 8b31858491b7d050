"""Tests of pathtracer/cli/: commands end to end, what they print, fuzzed input."""
