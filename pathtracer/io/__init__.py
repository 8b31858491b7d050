"""Reading and writing files: one module a format, and READERS (io/loader.py), the scene
formats by suffix. Called by the loader, the render set-up (environment maps) and the CLI.
"""
