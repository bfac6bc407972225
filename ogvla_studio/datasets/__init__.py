"""Recordings in and datasets out: the folder-dump importer, the training export and the LeRobot
v3 export (docs/DATASETS.md)."""
