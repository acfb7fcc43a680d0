"""Design files, their loader, the pipeline, the report and the `hexalign` command."""
