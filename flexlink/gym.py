"""Gymnasium environments of a flexible arm on its compiled model (the ``gym`` extra: ``pip install
'flexlink[gym]'``).  Importing this module registers ``flexlink/FlexArm-v0``::

    import gymnasium, flexlink.gym
    env = gymnasium.make("flexlink/FlexArm-v0", scenario="arm.toml", task="rest_to_rest", control_period=1e-3)
    venv = flexlink.gym.FlexArmVectorEnv("arm.toml", num_envs=1024, task="reach")   # one C call per step

``gymnasium.make("flexlink.gym:flexlink/FlexArm-v0", ...)`` imports it on the way.  See docs/gym.md.
"""

from flexlink.runtime.envs import ENV_ID, FlexArmEnv, FlexArmTask, FlexArmVectorEnv, register

__all__ = ["ENV_ID", "FlexArmEnv", "FlexArmTask", "FlexArmVectorEnv"]

register()
