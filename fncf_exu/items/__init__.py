"""Multibody items: bodies, markers, joints, connectors, loads, sensors; each owns its equations."""
