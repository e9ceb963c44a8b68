"""tfenv: terrain-following flight as a Gymnasium environment, on one physics model.

``import tfenv`` registers ``TerrainFollow-v0`` (the paper-1 case) and ``TerrainFollowRandom-v0``
(a procedural terrain per reset); ``gym.make("tfenv:TerrainFollow-v0")`` works without the import.
"""

from __future__ import annotations

from tfenv.aircraft import Aircraft
from tfenv.cost import CostModel
from tfenv.dem import from_dem  # rasterio and pyproj are imported only when it is called
from tfenv.generator import TerrainGenerator
from tfenv.mixture import TerrainMixture
from tfenv.scenarios import PAPER_CASES, Scenario, get_scenario, paper_aircraft, paper_terrain
from tfenv.terrain import Terrain

__version__ = "0.1.0"

__all__ = [
    "Aircraft",
    "CostModel",
    "PAPER_CASES",
    "Scenario",
    "Terrain",
    "TerrainGenerator",
    "TerrainMixture",
    "from_dem",
    "get_scenario",
    "paper_aircraft",
    "paper_terrain",
    "register_envs",
]


def register_envs() -> None:
    """Register the tfenv environments with Gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    # No registered TimeLimit: the environments truncate themselves after
    # tfenv.env.default_max_episode_steps (from Xf, the stall speed and the decision interval);
    # gym.make(..., max_episode_steps=N) / gym.make_vec(..., max_episode_steps=N) override it.
    specs = {
        "TerrainFollow-v0": {"scenario": "paper-1"},
        "TerrainFollowRandom-v0": {"random_terrain": True},
    }
    for env_id, kwargs in specs.items():
        if env_id not in registry:
            register(
                id=env_id,
                entry_point="tfenv.env:TerrainFollowEnv",
                vector_entry_point="tfenv.vector:TerrainFollowVectorEnv",
                kwargs=kwargs,
            )


register_envs()
