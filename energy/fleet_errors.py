"""The library audit's usage error (``energy.fleet``, ``energy.fleet_tables``)."""


class FleetUsageError(ValueError):
    """A request that cannot run (no programs found, ``jobs`` < 1, Dask not installed)."""
