"""crustflow: cobalt-rich crust maps and inventories from AUV/ROV survey data."""
__version__ = "0.1.0"
