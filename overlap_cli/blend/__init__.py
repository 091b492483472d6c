"""The only package that imports bpy: files, actions across Blender versions, F-Curves <-> Curve arrays, backup."""
