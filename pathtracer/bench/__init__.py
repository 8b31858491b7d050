"""The benchmark code that ships with the package, as ``pathtracer.bench`` (pyproject.toml maps it
from benchmarks/bench/, its only copy; the scripts in benchmarks/ and ``pathtracer bench`` run it).

- ``conventions``: the pdf-convention benchmark, ``run(out, quick=False, threads=None)``.
- ``references``: float64 closed-form BSDF weights, the benchmark's and the tests' yardstick.
- ``scenes``: scenes built in code (``make_scene``, shared with the tests) and the bundled scenes.
"""
from .conventions import run

__all__ = ["run"]
