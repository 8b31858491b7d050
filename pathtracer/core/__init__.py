"""The core: per-lane vector helpers, warps with their pdf twins, the pdf measures, the Sobol
sampler, numeric limits and errors. Imports nothing else of the package.
"""
