"""Run-file I/O: the HDF5 run file of SPEC §5 (format ``taichi-dem/1``) and the checkpoint inside it.

Depends on the engine only (a checkpoint is a Simulation's fields). :mod:`.runfile` writes run
files (frames, series, particles that left) and :mod:`.reading` opens and reads them; :mod:`.repair` and :mod:`.superblock` make a
killed run's file whole (the open-for-write mark); :mod:`.checkpoint`
saves and restores a Simulation's complete state, contact history included. Exports to other
formats (ParaView's XDMF) belong here too.
"""
from .checkpoint import checkpoint_info, get_json, put_json, restore_checkpoint, save_checkpoint
from .runfile import (
                      FORMAT,
                      FRAME_FIELDS,
                      OpenForWriteWarning,
                      OutputExistsError,
                      RunWriter,
                      latest_checkpoint,
                      open_run,
                      read_run,
)
from .repair import repair
from .superblock import clear_open_mark, is_marked_open

__all__ = ["checkpoint_info", "get_json", "put_json", "restore_checkpoint", "save_checkpoint", "FORMAT",
           "FRAME_FIELDS", "OpenForWriteWarning", "OutputExistsError", "RunWriter", "clear_open_mark",
           "is_marked_open", "latest_checkpoint", "open_run", "read_run", "repair"]
