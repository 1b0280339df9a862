"""SAC-Q (Scheduled Auxiliary Control): intentions, Retrace, the Boltzmann scheduler, trajectory
replay, the agent, its training loop and its bag reader."""
