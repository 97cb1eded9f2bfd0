"""Regenerate the bundled synthetic sample campaign, byte for byte: `python datasets/generate.py [FOLDER]`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uwmarl_cli.errors import UwmarlError
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.synth import write_sample_campaign


def main(argv: list[str] | None = None) -> int:
    """Write the sample campaign into FOLDER (default: `datasets/sample-campaign`) and list its files."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("folder", nargs="?", type=Path, default=SAMPLE_CAMPAIGN_DIR)
    parser.add_argument("--seed", type=int, default=2019, help="seed of every random number (default 2019)")
    args = parser.parse_args(argv)
    try:
        truth = write_sample_campaign(args.folder, args.seed)
    except UwmarlError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for rel, info in truth["files"].items():
        count = f"{info['records']} records" if info["format"] == "tlog" else f"{info['messages']} messages"
        print(f"{rel}: {info['bytes']} bytes, {count}, {info['temperature_samples']} samples")
    return 0


if __name__ == "__main__":
    sys.exit(main())
