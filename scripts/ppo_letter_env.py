"""PPO as it comes on viapoint/Letter-v0 (one episode per trial, one step per via-point), at the learner's
trial count: is that design hopeless for a standard RL agent? Prints one JSON line per seed.

    .venv/bin/python scripts/ppo_letter_env.py --seeds 0 1 2
"""

import argparse
import json

from viapoint.errors import InvalidInput
from viapoint.learning.ppo import letter_env_ppo

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--source", default="a", help="text or recording (default a)")
    parser.add_argument(
        "--episodes", type=int, default=1000, help="default 1000, about the learner's trial count on 'a', seed 0 (999)"
    )
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (default 0 1 2)")
    args = parser.parse_args()
    for seed in args.seeds:
        try:
            result = letter_env_ppo(args.source, args.episodes, seed)
        except InvalidInput as exc:  # the ppo extra missing, or a bad source or count
            parser.error(str(exc))
        print(json.dumps(result), flush=True)
