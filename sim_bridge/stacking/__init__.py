"""The SAC-Q box-stacking scene: world, Gymnasium env, sparse rewards and the scripted expert."""
