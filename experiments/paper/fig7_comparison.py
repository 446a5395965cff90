"""Fig. 7 of Shah & Vachhani (RA-L 2019): the comparison with [11], [14] and [37].

For each swarm size (200 and 400 agents) the four methods start from the same positions (drawn
with ``numpy.random.default_rng(seed)``) and run for the same time with the same step, peak
speed and safety distance (see :mod:`robotarium_agg.studies.comparison`).  Writes into ``--out``:

* ``metrics.json``: per size and method, the final mean distance, the home/arrival times, the
  minimum pair distance, the collisions (pair-steps and distinct pairs), solver statistics, wall
  times, the information table, the full spec, and the time series the figures are drawn from;
* ``fig7_<n>.png``: mean distance to O over time (like Fig. 7 left/right) and the minimum pair
  distance against d_phi, one figure per swarm size, drawn from ``metrics.json``.

Run::

    python experiments/paper/fig7_comparison.py --config experiments/paper/fig7_comparison.json \\
        --seed 1 --out out/fig7

``--sizes 30 --duration 40`` gives a quick look.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from robotarium_agg.core.errors import AggError, ConfigError, OptionError
from robotarium_agg.io.config import check_against, read_json_object
from robotarium_agg.studies.comparison import (
    INFORMATION,
    METHODS,
    ComparisonSpec,
    information_table_markdown,
    run_comparison,
    series_dict,
    summarize_run,
)

NAME = "fig7_comparison"
HERE = Path(__file__).resolve().parent
KEYS = {"comment", "sizes", "methods", "spec"}


def load(path: Path) -> dict[str, Any]:
    """The config, checked now (spec included): ConfigError naming the file and the key."""
    cfg = read_json_object(path)
    check_against(cfg, {"sizes": [1], "methods": ["sign_only"], "spec": {}}, file=str(path))
    try:
        for n in cfg.get("sizes", [1]):
            ComparisonSpec.from_dict(cfg["spec"], n=n)
    except KeyError as exc:
        raise ConfigError(f"{path}: key {exc.args[0]!r}: expected it, got none", file=str(path),
                          key=str(exc.args[0])) from exc
    except (AggError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"{path}: spec: {exc}", file=str(path), key="spec") from exc
    return cfg


def _clean(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None if math.isnan(o) else ("inf" if o > 0 else "-inf")
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    return o


def run(config: Path, seed: int, out: Path, *, sizes: list[int] | None = None,
        duration: float | None = None, figures: bool = True, verbose: bool = True
        ) -> dict[str, Any]:
    cfg = load(config)
    methods = list(cfg.get("methods", METHODS))
    spec_d = dict(cfg["spec"])
    if duration is not None:
        spec_d["duration"] = duration
    sizes = list(sizes or cfg["sizes"])
    out.mkdir(parents=True, exist_ok=True)
    result: dict[str, Any] = {"experiment": NAME, "seed": seed, "runs_per_size": 1,
                              "config": cfg, "information": {m: vars(INFORMATION[m]) for m in methods},
                              "information_markdown": information_table_markdown(methods),
                              "sizes": {}}
    for n in sizes:
        spec = ComparisonSpec.from_dict(spec_d, n=n)
        wall0 = time.perf_counter()

        def progress(method: str, t: float, _n: int = n, _spec: ComparisonSpec = spec,
                     _w0: float = wall0) -> None:
            if verbose and (t == 0 or abs(t % 30.0) < 1e-9 or t >= _spec.duration):
                print(f"[{NAME}] n={_n} {method}: t={t:.0f} s "
                      f"({time.perf_counter() - _w0:.0f} s wall)", file=sys.stderr, flush=True)

        _, runs = run_comparison(spec, seed, methods, progress=progress)
        result["sizes"][str(n)] = {
            "spec": spec.as_dict(),
            "metrics": {m: summarize_run(r, spec) for m, r in runs.items()},
            "series": {m: series_dict(r) for m, r in runs.items()},
        }
        (out / "metrics.json").write_text(json.dumps(_clean(result), indent=1))
    if figures:
        draw_figures(result, out)
        (out / "metrics.json").write_text(json.dumps(_clean(result), indent=1))
    return result


def draw_figures(result: dict[str, Any], out: Path) -> list[str]:
    """Write ``fig7_<n>.png`` from a metrics dict (as loaded from ``metrics.json``)."""
    from robotarium_agg.viz.comparison import comparison_figure
    names = []
    seed = result["seed"]
    for n_str, block in result["sizes"].items():
        spec_info = block["spec"]
        fig = comparison_figure(block["series"], n=int(n_str), d_phi=spec_info["d_phi"],
                                title=f"seed {seed}, dt = {spec_info['dt']:g} s")
        path = out / f"fig7_{n_str}.png"
        fig.savefig(path, format="png", dpi=fig.dpi)
        names.append(path.name)
    result["figures"] = names
    return names


def main(argv: list[str] | None = None) -> int:
    from robotarium_agg.cli import script
    from robotarium_agg.io.cliopts import add_options, positive_float, positive_int
    from robotarium_agg.io.outdir import fresh_output

    def add(ap: argparse.ArgumentParser) -> None:
        ap.add_argument("--config", type=Path, default=HERE / f"{NAME}.json")
        add_options(ap, "seed", default=1, help="random seed, integer >= 0 (default 1)")
        add_options(ap, "out", default=Path("out") / NAME, help=f"output folder (default out/{NAME})")
        ap.add_argument("--sizes", type=positive_int, nargs="+", default=None,
                        help="override the config's swarm sizes")
        ap.add_argument("--duration", type=positive_float, default=None,
                        help="override the duration [s]")
        add_options(ap, "overwrite")
        ap.add_argument("--no-figures", action="store_true")
        ap.add_argument("--replot", action="store_true",
                        help="only redraw the figures from <out>/metrics.json")

    def handle(args: argparse.Namespace) -> int:
        if args.replot:
            path = args.out / "metrics.json"
            if not path.is_file():
                raise OptionError(f"--replot: expected {path} from an earlier run, got no such file")
            res = json.loads(path.read_text())
            print("\n".join(draw_figures(res, args.out)))
            return 0
        with fresh_output(args.out, overwrite=args.overwrite) as stage:
            res = run(args.config, args.seed, stage, sizes=args.sizes, duration=args.duration,
                      figures=not args.no_figures, verbose=not getattr(args, "quiet", False))
        for n_str, block in res["sizes"].items():
            print(f"n = {n_str}")
            for m, s in block["metrics"].items():
                print(f"  {m:13s} final {s['final_mean_distance']:7.2f} m  arrive50/90 "
                      f"{s['t_arrive_50']:6.1f}/{s['t_arrive_90']:6.1f} s  min pair "
                      f"{s['min_pair_distance']:.3f} m  collisions {s['collision_pair_steps']} "
                      f"pair-steps, {s['distinct_colliding_pairs']} pairs  wall "
                      f"{s['wall_time']:.1f} s")
        print(f"files: {args.out}/metrics.json (every metric) and the figures")
        return 0

    return script(NAME, add, handle, argv, description=__doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
