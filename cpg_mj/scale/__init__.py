"""Studies at scale: sweep grids, Dask execution, benchmarks."""
