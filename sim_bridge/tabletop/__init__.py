"""The CALVIN-like tabletop: layout, desk, world, skills (preconditions, success detectors),
scripted experts, GMM skill rollouts and the Gymnasium envs (skill steps, SAC-N-GMM macro-steps)."""
