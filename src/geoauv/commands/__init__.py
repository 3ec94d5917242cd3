"""Sub-commands of the ``geoauv`` command line, one module each."""
