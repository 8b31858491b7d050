"""Tests of pathtracer/io/gltf: loading, extensions, the static pose."""
