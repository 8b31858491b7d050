"""The test suite: folders mirror the package (docs/testing.md)."""
