"""Time-history I/O: nCode DAC, MTS RPC III, MATLAB .mat, CSV and .npz.

Byte layouts follow ``docs/file-formats.md``. Every reader raises
:class:`vmast.errors.FileFormatError` (a ``ValueError``) naming the file and the problem.
"""

from vmast.io.channel import Channel, ChannelSet

__all__ = ["Channel", "ChannelSet"]
