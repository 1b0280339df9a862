"""SAC-N-GMM (Phase II): the skill-conditioned SAC refiner, its autoencoder and agent, refiner
policies, the macro-step decision (``macro_step``), Stochastic Skill Pretraining (``ssp``),
the graph refiner's transitions, and rollout bags (``rollout_writer`` writes them,
``rollout_bag`` reads them back into a replay buffer)."""
