"""Files that appear whole: a finished temporary file moved into place with the user's permissions."""

from __future__ import annotations

import os


def publish(tmp, path) -> None:
    """Give ``tmp`` (made 0600 by ``mkstemp``) the permissions a new file gets under the umask, then
    move it to ``path`` atomically."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)
