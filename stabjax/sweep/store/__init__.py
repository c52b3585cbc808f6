"""Where results go: the partial-results directory, output safety, the Dataset, the Zarr stream."""
