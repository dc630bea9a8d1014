"""Time-history I/O: nCode DAC, MTS RPC III, MATLAB .mat, CSV and .npz.

Byte layouts and conventions are in ``docs/file-formats.md`` and ``docs/io.md``. Every
reader raises :class:`vmast.errors.FileFormatError` (a ``ValueError``) naming the file
and the problem; every writer writes atomically (temporary file + rename).
"""

from vmast.io.channel import Channel, ChannelSet
from vmast.io.csvfile import read_csv, write_csv
from vmast.io.dac import parse_dac, read_dac, write_dac
from vmast.io.events import EventSource, discover_events, read_event, split_event_filename
from vmast.io.matfile import read_mat, write_mat
from vmast.io.npzfile import read_npz, write_npz
from vmast.io.rpc3 import parse_rpc3, read_rpc3, write_rpc3
from vmast.io.timeseries import read_timeseries, write_timeseries

__all__ = [
    "Channel", "ChannelSet",
    "read_dac", "parse_dac", "write_dac",
    "read_rpc3", "parse_rpc3", "write_rpc3",
    "read_mat", "write_mat", "read_csv", "write_csv", "read_npz", "write_npz",
    "read_timeseries", "write_timeseries",
    "EventSource", "split_event_filename", "discover_events", "read_event",
]
