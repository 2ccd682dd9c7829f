"""The benchmarks of ``oac-drake bench NAME``: one module per benchmark, each with ``main(argv)``
that prints its figures and writes JSON. They ship inside the package, so an installed
``oac-drake`` finds them from any directory."""
