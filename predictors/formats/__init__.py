"""pushtrack's file formats, one module per file: the trial directory (trial), TUM trajectories (tum) and the
trial's video (video). Each has a reader that raises BadInput naming the file, and a writer."""
