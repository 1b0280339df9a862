"""The commands that need the simulator or the graph: the launcher (``skillgraph run``),
demonstrations, training, evaluation and the training reports."""
