"""Tests of pathtracer/integrator: analytic scenes, AOVs, kind queues, ray leaks, stability, transmission and absorption."""
