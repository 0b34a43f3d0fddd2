"""Prefect flows of crustflow: wiring of library calls only (see flows/README.md)."""
