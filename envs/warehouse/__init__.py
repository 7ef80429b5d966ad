"""Seed 000's smart-warehouse AGV navigation task."""

from envs.warehouse.config import WarehouseConfig
from envs.warehouse.scenario import WarehouseCore
from envs.warehouse.warehouse import WarehouseEnv, env, parallel_env, raw_env

__all__ = ["WarehouseConfig", "WarehouseCore", "WarehouseEnv", "env", "parallel_env", "raw_env"]
