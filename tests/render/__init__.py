"""Tests of pathtracer/render: settings, determinism, the film, the cluster, denoising."""
