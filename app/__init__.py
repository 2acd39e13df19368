"""groupmood: how groups of people felt in front of a social robot, and when."""

__version__ = "0.1.0"
