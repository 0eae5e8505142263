"""What a session leaves behind and what reads it back: the MCAP session log, its reader, the
CSV export, the off-line replay and the run folder with its summary files."""
