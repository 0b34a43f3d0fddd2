"""What people look at: the cruise summary, exports for GIS, the store's status, training figures."""
