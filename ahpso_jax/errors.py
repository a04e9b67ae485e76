"""`ConfigError`: a bad configuration key or value, reported to the user as one line.

Its own module so that everything that checks a user's input (the config, the
sweep, the algorithm and environment registries) raises the same error without
importing the config; the CLI prints the line and exits with status 2.
"""


class ConfigError(ValueError):
    """A bad configuration key or value; the message is one line for the user."""
