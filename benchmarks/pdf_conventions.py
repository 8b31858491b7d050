"""The pdf-convention benchmark: speed and float32 error of every lobe's sampling under the
projected, solid-angle and reciprocal conventions, and whole renders' error against time.

    python benchmarks/pdf_conventions.py --out DIR [--quick] [--threads N]

Writes DIR/report.md, DIR/results.json and DIR/error_vs_time.png (needs the `bench` extra for the
plot: pip install -e '.[bench]'). References are cached in DIR. The code is benchmarks/bench/
(installed as pathtracer.bench, which `pathtracer bench conventions` runs); see its conventions.py.
"""
import argparse

from pathtracer.bench.conventions import run

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--quick", action="store_true", help="small sizes, for a smoke test")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    print(run(args.out, quick=args.quick, threads=args.threads))
