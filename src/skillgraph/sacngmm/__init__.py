"""SAC-N-GMM (Phase II): the skill-conditioned SAC refiner, its autoencoder and agent, refiner
policies, the graph refiner's transitions, and rollout bags."""
