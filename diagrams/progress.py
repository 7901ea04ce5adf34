"""Progress bars (tqdm) for the long commands: shown only where stderr is a terminal, so logs, pipes
and CI stay clean."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress(total: int, unit: str, enabled: bool = True, desc: str | None = None, initial: int = 0) -> tqdm:
    """A tqdm bar on stderr with an ETA; silent unless `enabled` and stderr is a terminal."""
    return tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True,
                disable=not (enabled and sys.stderr.isatty()))
