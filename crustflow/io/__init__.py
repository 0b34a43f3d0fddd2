"""Readers and writers of the ship formats (``docs/formats.md``): nav CSV, point tiles, ping files,
dive/cruise TOML, labels and samples. No store access here: ``crustflow.stages.ingest`` writes the store."""
