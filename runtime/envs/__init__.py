"""Gymnasium environments on the compiled model (needs the optional ``gymnasium``: the ``gym`` extra).

The floor above ``app``: an environment is built from a scenario file validated exactly as every
command validates it (``app.guards.load_checked``), so it imports the application layer.
"""

from .flexarm import FlexArmEnv, FlexArmTask, FlexArmVectorEnv

ENV_ID = "flexlink/FlexArm-v0"

__all__ = ["ENV_ID", "FlexArmEnv", "FlexArmTask", "FlexArmVectorEnv", "register"]


def register() -> None:
    """Register ``flexlink/FlexArm-v0`` with Gymnasium (once; repeated calls do nothing)."""
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="flexlink.runtime.envs.flexarm:FlexArmEnv",
            vector_entry_point="flexlink.runtime.envs.flexarm:FlexArmVectorEnv",
            disable_env_checker=False,
        )
