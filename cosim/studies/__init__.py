"""Studies: study files expanded into cases, sweeps on Dask, the extended test, design, paper tests."""
