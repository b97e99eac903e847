"""The Zarr store and its checks: layout, invariants, the sha256 manifest."""
