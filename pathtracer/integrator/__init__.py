"""The wavefront integrator: path state, stages, light sampling, visibility, the Embree wrapper.
"""
