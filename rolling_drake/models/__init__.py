"""Robot models shipped with rolling_drake (SDFormat), read with importlib.resources."""
