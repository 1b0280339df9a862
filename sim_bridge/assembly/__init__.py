"""The gear-assembly scene of SAC-Q (the report's Siemens-style challenge)."""
