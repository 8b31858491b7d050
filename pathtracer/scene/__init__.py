"""The scene as data: triangles, the material table, cameras, lights, textures and environment
maps. No file reads (io/ reads files) and no shading (materials/ evaluates).
"""
