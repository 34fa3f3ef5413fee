"""Coupling to other simulators: contact force mapping, DEM load histories."""
