"""Reproduce the seed chapter's three validation figures (5.7, 5.8, 5.9).

    python examples/seed_cases.py [DIR]

Writes fig5_7_stack_energy.png, fig5_8_relaxation.png and fig5_9_chain_wave.png to
DIR (default ./seed_figures) and prints the measured figures beside the seed's.
The cases run in float64, as ``dshaft validate`` does by default.
"""

import sys
from pathlib import Path

import jax

from dshaft.validation import mechanics


def main():
    # float64 must be enabled before any array is built; the cases then get the
    # dtype explicitly.
    jax.config.update("jax_enable_x64", True)
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "seed_figures")
    out.mkdir(parents=True, exist_ok=True)
    cases = (mechanics.stack_cases(False, out, "float64")
             + mechanics.chain_cases(False, out, "float64"))
    for c in cases:
        print(f"{c.name:24s} {c.value:12.6g} (reference {c.reference:.6g}) "
              f"{'pass' if c.passed else 'FAIL'}  {c.note}")
    print(f"figures in {out}/")


if __name__ == "__main__":
    main()
