"""Plug-ins as a package outside bathyplan would write them: one module each, found through
the registry's entry points (``tests/test_registry.py`` registers them)."""
