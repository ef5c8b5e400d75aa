"""The coverage engine: surface samples, what a sensor pose measures, and coverage metrics."""
