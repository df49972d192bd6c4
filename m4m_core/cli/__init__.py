"""The ``m4m`` command line."""
