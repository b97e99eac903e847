"""The bottom room every other room may use: errors, units, paths, provenance, executors, rendering."""
