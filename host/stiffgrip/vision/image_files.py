"""Reading an image file, and saying when it is damaged.

OpenCV decodes a JPEG or PNG that was cut short without an error: the missing rows come back
grey, and a detector then reports "not found" for a file that is simply broken. The formats
end with a fixed marker (JPEG's EOI, PNG's IEND chunk), so a cut file is told by its tail.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

JPEG_START, JPEG_END = b"\xff\xd8", b"\xff\xd9"
PNG_START, PNG_END = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"  # IEND and its CRC
TAIL_BYTES = 64  # where the end marker must be; some writers pad a few bytes after it


def image_damage(path: str | Path) -> str:
    """Why the JPEG or PNG at path is damaged ("" when it ends as its format must, or is of
    another format). OSError if it cannot be read."""
    with Path(path).open("rb") as file:
        head = file.read(len(PNG_START))
        file.seek(0, 2)
        size = file.tell()
        file.seek(max(0, size - TAIL_BYTES))
        tail = file.read()
    if head.startswith(JPEG_START) and JPEG_END not in tail:
        return "the JPEG is cut short (no end-of-image marker)"
    if head == PNG_START and PNG_END not in tail:
        return "the PNG is cut short (no IEND chunk)"
    return ""


def read_image(path: str | Path) -> tuple[np.ndarray | None, str]:
    """(the BGR image or None, what is wrong with the file or ""): None with a reason when
    it is missing or cannot be decoded; an image with a reason when it decoded but is
    damaged (part of it is not the picture)."""
    path = Path(path)
    if not path.is_file():
        return None, "no such file"
    try:
        damage = image_damage(path)
    except OSError as error:
        return None, f"cannot be read ({error.strerror})"
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        return None, "not a readable image"
    return image, damage
