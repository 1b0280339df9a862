"""Reinforcement-learning parts both papers share: the SAC update rule and replay buffers."""
