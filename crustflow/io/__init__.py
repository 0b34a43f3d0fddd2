"""Readers of the ship formats (``shared/spec/formats.md``) and the cruise store."""
