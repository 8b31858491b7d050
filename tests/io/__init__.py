"""Tests of pathtracer/io: OBJ, MTL, previews."""
