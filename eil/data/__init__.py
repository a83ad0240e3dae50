"""Datasets: the HDF5 format (schema, reader, atomic writer), episodes as arrays, videos."""
