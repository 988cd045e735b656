"""Run an experiment file, as ``globalcoop run`` does: ``python experiments/run.py EXPERIMENT.toml --out DIR``."""

import sys

from globalcoop.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", *sys.argv[1:]]))
