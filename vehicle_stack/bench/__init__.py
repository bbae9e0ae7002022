"""The benchmarks of issue 7: one module per figure (``python -m vehicle_stack.bench.NAME``
prints its JSON), ``benchlib`` their shared parts, ``suite`` all of them in one run
(``vehicle-stack bench``)."""
