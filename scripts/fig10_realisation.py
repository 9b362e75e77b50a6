"""Pick and ship the Fig. 10 realisation of a preset: the training run whose large-vein flows
show S1 and S2 in the most veins (:func:`model.uq.analysis.select_realisation`).

    .venv/bin/python scripts/fig10_realisation.py --preset reference \
        [--store runs/acc-reference-train]

Searches the completed training runs of ``--store`` (default: the paper study's store
``runs/PRESET`` when it exists, else the accurate surrogate's ``runs/acc-PRESET-train``) and
writes ``assets/surrogates/paper-PRESET/realisation.npz`` (MPA pressure and all flows of that
run, its parameters, how many runs were searched and in how many large veins it shows S1 and
S2), which the notebook and ``python -m model study`` figures read from a clone.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model import io  # noqa: E402
from model.settings import preset as preset_settings  # noqa: E402
from model.uq.analysis import select_realisation  # noqa: E402
from model.uq.ensemble import load_ensemble  # noqa: E402
from model.uq.study import save_realisation  # noqa: E402
from model.uq.surrogate import surrogate_dir  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=("reference", "corrected"), required=True)
    ap.add_argument("--store", type=Path, default=None)
    args = ap.parse_args()
    store = args.store
    if store is None:
        store = ROOT / "runs" / args.preset
        if not (store / "design.json").exists():
            store = ROOT / "runs" / f"acc-{args.preset}-train"
    X, rec, ids = load_ensemble(store, "training", fields=["flow", "pressure"])
    settings = preset_settings(args.preset)
    network = io.load_network(settings.network)
    from model.params import bounds
    from model.uq.surrogate import record_output_layout

    t = np.asarray(record_output_layout(network)["flow"]["coords"]["time"], dtype=float)
    r = select_realisation(X, rec, list(bounds()), t, network=network,
                           location=settings.qoi_location)
    r["id"] = int(ids[r["index"]])
    r["source"] = store.name
    path = save_realisation(r, surrogate_dir(f"paper-{args.preset}"))
    print(f"{args.preset}: run {r['id']} of {store.name} ({r['n_searched']} searched): S1 and S2 "
          f"in {r['n_veins_s1_s2']} of 4 large veins -> {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
