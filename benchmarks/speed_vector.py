"""Batched env speed table: ``python benchmarks/speed_vector.py`` = ``sosmc-gym speed --vector``."""

import sys

from sosmc_gym.cli import main

if __name__ == "__main__":
    sys.exit(main(["speed", "--vector", *sys.argv[1:]]))
