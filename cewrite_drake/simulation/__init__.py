"""The simulation layer: the scenario schema, the one diagram builder and runner, divergence checks,
metrics, outputs and recording, for both robots.
"""
