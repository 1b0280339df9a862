"""What every node shares: the ``main`` shape and parameter table, the spinner, start-up waits."""
