"""ff3d: the 3D-F2 planning engine (no UI, no server)."""
