"""Materials: the Lobe interface, one module a lobe family, the registry of material kinds, and
the per-hit parameters and shading frames the lobes read.
"""
