"""Test configuration: one torch thread (2-core CI machines), headless rendering."""

import os

import torch as th

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
th.set_num_threads(1)
