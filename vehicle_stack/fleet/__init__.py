"""Fleet replay: many drives, one Dask task each, a results table, regression against a
baseline (``vehicle-stack fleet``). Needs the ``fleet`` extra (dask[distributed], pyarrow),
imported by the modules that use them, not here."""
