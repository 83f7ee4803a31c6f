"""Observations from real object annotations: text embeddings, view features and their HDF5 store,
knowledge vectors, 3-D object positions, the ego-centric map input, and landmark entities."""
