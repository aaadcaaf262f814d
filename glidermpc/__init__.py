"""glidermpc: optimal and receding-horizon control of underwater-glider pull-ups.

Kept light on import: heavy modules (scipy.integrate, cvxpy, matplotlib) load where used.
"""
__version__ = "0.1.0"
