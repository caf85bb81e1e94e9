"""rolling_drake: exact rolling contact between smooth rigid bodies, on Drake."""

__version__ = "0.1.0"
