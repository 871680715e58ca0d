"""The results contract and its one reader and writer, which the launcher (``sketchsweep``)
and ``analysis`` both stand on (docs/layout.md):

- ``columns.py``: every column and its type, the splits, the trial name, every file name;
- ``storage.py``: Parquet parts, npz sketches and checkpoints in a local folder or under a URI,
  written (``ParquetSink``) and read back (``read_parts``, ``latest_checkpoint``, ...);
- ``files.py``: every file written whole or not at all;
- ``storage_error.py``: what an error met reaching storage means, in one line with its fix;
- ``sink.py``: the ``Sink`` a trial hands its results to, one of a list (storage is one).

It imports nothing else of ``trainables`` (pyproject.toml's import contracts), nor torch.
"""
