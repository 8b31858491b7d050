"""Tests of pathtracer/scene: textures and environment maps."""
