"""Drake systems: the cell builder, depth noise and the coverage system."""
