"""The faces of ff3d: the viser browser app and the REST API."""
