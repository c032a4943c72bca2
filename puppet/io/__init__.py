"""Import and export: BVH, glTF 2.0, CSV."""
