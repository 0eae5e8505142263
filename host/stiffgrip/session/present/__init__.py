"""How a session is shown: the terminal's progress lines, the self-contained report.html and the
live view in a browser."""
