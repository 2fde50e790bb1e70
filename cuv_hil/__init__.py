"""cuv-hil: MAVLink hardware-in-the-loop bridge for the Canterbury hover-capable underwater vehicle."""

__version__ = "0.1.0"
