"""The ``bathyplan`` command line."""
