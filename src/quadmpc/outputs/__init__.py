"""What a run writes: folders, files, plots, the HTML report, animations."""
