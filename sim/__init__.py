"""The closed-loop world: ocean, plant (truth model), actuators, sensors and scenarios.

Nothing in the ``glidermpc`` library imports this package; the command line may.
"""
