"""Write the shipped surrogates' held-out accuracy tables (README and docs/surrogates/direct.md).

Prints the multi-fidelity tables for the README (between its ``accuracy tables`` markers)
and writes the direct surrogates' tables to ``docs/surrogates/direct.md``; the tests check
that both hold exactly what the shipped metadata says (``tests/uq/test_shipped_accurate.py``).

    python scripts/accuracy_tables.py
"""

from __future__ import annotations

from pathlib import Path

from model.uq.accurate import accuracy_markdown
from model.uq.surrogate import load_surrogate

NAMES = ("corrected", "reference", "boundary-corrected", "boundary-reference")
ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    direct = ["# The direct surrogates: held-out accuracy", "",
              "The shipped surrogates predict with the linear model plus a PCE of solver - "
              "linear (README, *The shipped surrogates*). Each also carries the direct POD + "
              "PCE of the solver's outputs, which gives the prior statistics, the Sobol' "
              "indices and the fast path for sampling many points (`load_surrogate(NAME, "
              "fidelity=\"direct\")`, calibration, the dashboard's prior bands). Its accuracy "
              "on the same held-out test runs, generated from its metadata by "
              "`scripts/accuracy_tables.py`:", ""]
    for name in NAMES:
        sur = load_surrogate(name)
        print(f"`{name}`:\n\n{accuracy_markdown(sur.metadata)}\n")
        d = getattr(sur, "direct", sur)
        direct += [f"## `{name}`", "", accuracy_markdown(d.metadata), ""]
    (ROOT / "docs" / "surrogates" / "direct.md").write_text("\n".join(direct))


if __name__ == "__main__":
    main()
