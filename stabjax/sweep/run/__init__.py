"""Running chunks: in this process or as Dask tasks, resumed from the partial directory."""
