"""Stage adapters: each reads a section's inputs from the store, calls the science and writes its results.

They read other stages' results only through the store layer, never by importing each other.
"""
