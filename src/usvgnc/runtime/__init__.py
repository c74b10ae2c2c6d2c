"""Real-time guidance on a vehicle: ``usvgnc run`` (MAVLink / NMEA), ``usvgnc sitl`` (the
simulator as a MAVLink boat), MCAP logs and their replay."""
