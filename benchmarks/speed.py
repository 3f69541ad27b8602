"""Scalar env speed against Pendulum-v1: ``python benchmarks/speed.py`` = ``sosmc-gym speed``."""

import sys

from sosmc_gym.cli import main

if __name__ == "__main__":
    sys.exit(main(["speed", *sys.argv[1:]]))
