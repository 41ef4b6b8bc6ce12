"""Converting whole libraries: the local batch and a Dask cluster."""
