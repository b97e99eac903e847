"""The bottom room every other room may use: errors, units, paths, observation sizes, provenance,
executors, rendering."""
