"""Argument parsing shared by the analysis scripts (they only call the library)."""

import argparse


def parser(doc: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=doc)
    p.add_argument("--quick", action="store_true", help="coarser grids, fewer horizons")
    p.add_argument("--out", default="analysis-out", help="output directory")
    return p
