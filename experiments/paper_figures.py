"""Reproduce the paper's Table 3, Fig. 4 and Fig. 6 into a folder (same as `cpg-mj paper`).

    python experiments/paper_figures.py --out results/paper
"""

import argparse

import cpg_mj


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="results/paper")
    args = p.parse_args(argv)
    cpg_mj.reproduce_paper(args.out)


if __name__ == "__main__":
    main()
