"""2-D FML tour: learn two demonstrations around an obstacle, plan with and without
auto-learning, add a dynamic obstacle; writes a figure (headless)."""

import argparse

from fml_drake.demo2d import run_demo

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="out/demo2d")
    run_demo(parser.parse_args().out)
