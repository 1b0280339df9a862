"""The robot both worlds share: the Panda and its Cartesian pose-target controller, cameras,
and the C-banner silencer for PyBullet."""
