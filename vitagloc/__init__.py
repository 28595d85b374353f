"""vitagloc: factor-graph localization for warehouse robots."""

__version__ = "0.1.0"
