"""modelgen: symbolic pendulum models to verified, allocation-free C controllers."""

__version__ = "0.1.0"
