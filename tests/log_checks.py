"""Checks on a session's MCAP log that several tests share."""

from __future__ import annotations

from pathlib import Path

from mcap.reader import make_reader


def topics_without_messages(path: Path) -> list[str]:
    """The topics the log declares (a channel each) that carry no message."""
    with path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None, f"{path}: no summary"
    counts = summary.statistics.channel_message_counts
    return sorted(channel.topic for channel_id, channel in summary.channels.items()
                  if counts.get(channel_id, 0) == 0)
